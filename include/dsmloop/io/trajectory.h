#pragma once
// Trajectories: timestamped poses T_world_cam (camera-to-world), read and written as
// TUM ("t tx ty tz qx qy qz qw", seconds), EuRoC/ASL CSV (ns, p, quaternion w first) and
// KITTI (row-major 3x4 per line; paired by index, timestamps are the line index unless given).
#include <cstdint>
#include <string>
#include <vector>

#include "dsmloop/geometry/se3.h"

namespace dsmloop {

enum class TrajectoryFormat { Auto, Tum, Euroc, Kitti };

/// Parses "tum", "euroc", "kitti", "auto"; throws InputError otherwise.
TrajectoryFormat parseTrajectoryFormat(const std::string& name);
std::string toString(TrajectoryFormat f);

struct Trajectory {
  std::vector<int64_t> t_ns;  ///< timestamps in nanoseconds (KITTI: index unless times given)
  std::vector<SE3> T_world_cam;
  bool by_index = false;  ///< true for KITTI files: associate by line index, not by time

  size_t size() const { return t_ns.size(); }
  bool empty() const { return t_ns.empty(); }
  void push_back(int64_t t, const SE3& T) {
    t_ns.push_back(t);
    T_world_cam.push_back(T);
  }
};

/// Guesses the format from the file's content (comma-separated -> EuRoC, 12 columns -> KITTI,
/// 8 columns -> TUM). Throws InputError naming the file when it cannot.
TrajectoryFormat detectTrajectoryFormat(const std::string& path);

/// Reads a trajectory. Throws InputError (naming the file and the line) for a missing file,
/// wrong column counts, non-numbers, NaN/inf, non-unit quaternions that cannot be normalised,
/// or an empty file. Timestamps must strictly increase (TUM/EuRoC).
Trajectory readTrajectory(const std::string& path, TrajectoryFormat format = TrajectoryFormat::Auto);

struct TrajectoryReadOptions {
  /// Accept repeated timestamps (non-decreasing instead of strictly increasing), as evo does; some
  /// published estimates have them (evo's own V102.txt). Off by default: a repeated stamp is
  /// usually a broken file.
  bool allow_duplicate_timestamps = false;
};
/// readTrajectory with options.
Trajectory readTrajectory(const std::string& path, TrajectoryFormat format, const TrajectoryReadOptions& options);

/// readTrajectory on the text of a trajectory file; `source` names it in error messages.
Trajectory parseTrajectory(const std::string& text, const std::string& source,
                           TrajectoryFormat format = TrajectoryFormat::Auto, const TrajectoryReadOptions& options = {});

/// Writes a trajectory; TUM timestamps in seconds with 9 decimals. Throws InputError on I/O failure.
void writeTrajectory(const std::string& path, const Trajectory& traj, TrajectoryFormat format);

/// Timestamp conversions (ns <-> s) used at the edges of the program.
inline double nsToSec(int64_t t_ns) { return static_cast<double>(t_ns) * 1e-9; }
int64_t secToNs(double t_s);
/// Parses a decimal seconds string ("1403715273.262142976") exactly into nanoseconds.
int64_t parseSecondsToNs(const std::string& s);

}  // namespace dsmloop
