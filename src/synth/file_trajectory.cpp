// Trajectory files (TUM / EuRoC ground truth) as camera motion for the renderer. Kept in its own
// translation unit: it is the only part of synth that needs io's trajectory reader.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/motion.h"
#include "dsmloop/util/error.h"

namespace dsmloop::synth {

SE3 eurocCam0InBody() {
  Mat4 T;
  T << 0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975, 0.999557249008, 0.0149672133247,
      0.025715529948, -0.064676986768, -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949, 0.0,
      0.0, 0.0, 1.0;
  return SE3(T);
}

namespace {
class FileTrajectory : public SynthTrajectory {
 public:
  FileTrajectory(std::vector<double> t, std::vector<SE3> poses, std::string desc)
      : t_(std::move(t)), poses_(std::move(poses)), desc_(std::move(desc)) {}
  SE3 poseAt(double t) const override {
    if (t <= t_.front()) return poses_.front();
    if (t >= t_.back()) return poses_.back();
    const size_t i = static_cast<size_t>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin());
    const double u = (t - t_[i - 1]) / (t_[i] - t_[i - 1]);
    return SE3::interpolate(poses_[i - 1], poses_[i], u);
  }
  double duration() const override { return t_.back(); }
  double period() const override { return t_.back(); }
  std::string describe() const override { return desc_; }

 private:
  std::vector<double> t_;
  std::vector<SE3> poses_;
  std::string desc_;
};
}  // namespace

std::unique_ptr<SynthTrajectory> loadTrajectoryFile(const TrajectoryOptions& o, const Scene& scene) {
  o.check();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(o.name, ec))
    throw InputError(o.name, "no such built-in trajectory (" + std::string("circle, figure8, excursion, corridor_laps") +
                                 ") and no such file");
  Trajectory traj = readTrajectory(o.name, TrajectoryFormat::Auto);
  if (traj.size() < 2) throw InputError(o.name, "a trajectory needs at least 2 poses");
  // Into the renderer's z-up world.
  const std::string up = o.world_up == "auto" ? (traj.by_index ? "-y" : "z") : o.world_up;
  if (up == "-y") {
    // (x, y, z) -> (x, z, -y): the file's -y becomes z.
    Mat3 R;
    R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
    const SE3 T_up_file(R, Vec3::Zero());
    for (SE3& T : traj.T_world_cam) T = T_up_file * T;
  }
  std::vector<double> t;
  std::vector<SE3> poses;
  std::string frame = traj.by_index && o.file_frame == "auto" ? "camera" : o.file_frame;
  if (frame == "auto") {
    // The reading whose image 'down' (camera y) points most along the world's -z (z is up).
    double down_cam = 0, down_body = 0;
    const SE3 T_bc = eurocCam0InBody();
    for (size_t i = 0; i < traj.size(); ++i) {
      down_cam -= traj.T_world_cam[i].rotation().col(1).z();
      down_body -= (traj.T_world_cam[i] * T_bc).rotation().col(1).z();
    }
    frame = down_body > down_cam ? "euroc_body" : "camera";
  }
  const SE3 T_body_cam = frame == "euroc_body" ? eurocCam0InBody() : SE3();
  for (size_t i = 0; i < traj.size(); ++i) {
    t.push_back(traj.by_index ? static_cast<double>(i) / o.index_rate_hz : nsToSec(traj.t_ns[i] - traj.t_ns[0]));
    poses.push_back(traj.T_world_cam[i] * T_body_cam);
  }
  std::ostringstream desc;
  desc << "file " << o.name << " (" << traj.size() << " poses, " << t.back() << " s, as " << frame << " poses";
  if (traj.by_index) desc << " at " << o.index_rate_hz << " Hz";
  if (up != "z") desc << ", world up " << up;
  desc << ")";
  if (o.fit) {
    Vec3 lo = poses[0].translation(), hi = lo;
    for (const SE3& p : poses) {
      lo = lo.cwiseMin(p.translation());
      hi = hi.cwiseMax(p.translation());
    }
    const Vec3 extent = hi - lo, room = scene.free_hi - scene.free_lo;
    double scale = 1.0;
    for (int k = 0; k < 3; ++k)
      if (extent[k] > room[k]) scale = std::min(scale, room[k] / extent[k]);
    const Vec3 c_traj = 0.5 * (lo + hi), c_free = 0.5 * (scene.free_lo + scene.free_hi);
    for (SE3& p : poses) p.translation() = c_free + scale * (p.translation() - c_traj);
    desc << ", fitted: centred in the free region, scale " << scale;
  }
  return std::make_unique<FileTrajectory>(std::move(t), std::move(poses), desc.str());
}

std::unique_ptr<SynthTrajectory> makeTrajectory(const TrajectoryOptions& o, const Scene& scene) {
  if (isBuiltinTrajectory(o.name)) return makeBuiltinTrajectory(o, scene);
  return loadTrajectoryFile(o, scene);
}

}  // namespace dsmloop::synth
