#pragma once
// Camera trajectories of the synthetic renderer: built-in smooth closed loops (continuous-time,
// periodic) or a trajectory file (TUM / EuRoC CSV) resampled by SE(3) interpolation.
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/synth/scene.h"

namespace dsmloop::synth {

struct TrajectoryOptions {
  /// Built-in name (circle, figure8, excursion, corridor_laps) or a path to a TUM / EuRoC file.
  std::string name = "circle";
  double speed = 1.0;    ///< built-ins: scale on the nominal speed (time runs `speed` times faster)
  double start_s = 0.0;  ///< start this many seconds into the trajectory
  /// Files: what the poses are. "camera": camera-to-world; "euroc_body": EuRoC IMU body poses,
  /// turned into cam0 poses with EuRoC's cam0 T_BS; "auto": whichever of the two makes the
  /// image's 'down' (camera y) point most along the world's -z (the world is z-up).
  std::string file_frame = "auto";
  /// Files: translate the positions so their bounding box is centred in the scene's free region,
  /// and shrink them (uniformly, never enlarge) when they do not fit. Rotations are kept.
  bool fit = true;
  /// Files: which direction of the file's world is up. "z"; "-y" (KITTI: the world is the first
  /// camera's, y pointing down); "auto": "-y" for KITTI pose files, "z" otherwise. The poses are
  /// turned into the renderer's z-up world.
  std::string world_up = "auto";
  /// Files without timestamps (KITTI poses): pose i is at i / index_rate_hz seconds.
  double index_rate_hz = 10.0;

  template <class V>
  void visit(V& v) {
    v("name", name); v("speed", speed); v("start_s", start_s); v("file_frame", file_frame); v("fit", fit);
    v("world_up", world_up); v("index_rate_hz", index_rate_hz);
  }
  void check() const;
};

class SynthTrajectory {
 public:
  virtual ~SynthTrajectory() = default;
  /// Camera-to-world pose at time t (seconds from the start of the trajectory).
  virtual SE3 poseAt(double t_s) const = 0;
  /// Length in seconds (infinity for the periodic built-ins).
  virtual double duration() const { return std::numeric_limits<double>::infinity(); }
  /// Time of one loop (built-ins) or the duration (files).
  virtual double period() const = 0;
  virtual std::string describe() const = 0;
};

/// Names of the built-in trajectories.
std::vector<std::string> trajectoryNames();
/// One line per built-in, for --list.
std::string trajectoryDescription(const std::string& name);
/// True when `name` is a built-in trajectory name.
bool isBuiltinTrajectory(const std::string& name);

/// Built-in trajectory fitted to the scene's layout. Throws InputError for unknown names or a
/// trajectory that does not fit the scene (e.g. circle in the corridor).
std::unique_ptr<SynthTrajectory> makeBuiltinTrajectory(const TrajectoryOptions& options, const Scene& scene);
/// Trajectory from a file (defined in a separate translation unit; uses io/trajectory.h's
/// readTrajectory). Throws InputError for a bad file.
std::unique_ptr<SynthTrajectory> loadTrajectoryFile(const TrajectoryOptions& options, const Scene& scene);
/// Either of the above.
std::unique_ptr<SynthTrajectory> makeTrajectory(const TrajectoryOptions& options, const Scene& scene);

/// EuRoC MAV's cam0 in its IMU body frame (T_BS of cam0/sensor.yaml).
SE3 eurocCam0InBody();

/// Body (x forward, y left, z up; yaw, pitch up, roll) to camera (z forward, x right, y down).
SE3 poseFromYawPitchRoll(const Vec3& position, double yaw, double pitch, double roll);

}  // namespace dsmloop::synth
