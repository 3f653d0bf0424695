// Built-in camera trajectories: smooth closed loops with hand-held / drone-like motion.
#include <algorithm>
#include <cmath>

#include "dsmloop/synth/motion.h"
#include "dsmloop/util/options.h"

namespace dsmloop::synth {

void TrajectoryOptions::check() const {
  requireOption(!name.empty(), "trajectory.name", "must not be empty");
  requireOption(std::isfinite(speed) && speed > 0.05 && speed <= 10, "trajectory.speed", "must be in (0.05, 10]");
  requireOption(std::isfinite(start_s) && start_s >= 0, "trajectory.start_s", "must be >= 0");
  requireOption(file_frame == "auto" || file_frame == "camera" || file_frame == "euroc_body",
                "trajectory.file_frame", "must be auto, camera or euroc_body");
  requireOption(world_up == "auto" || world_up == "z" || world_up == "-y", "trajectory.world_up",
                "must be auto, z or -y");
  requireOption(std::isfinite(index_rate_hz) && index_rate_hz > 0 && index_rate_hz <= 10000, "trajectory.index_rate_hz",
                "must be in (0, 10000]");
}

std::vector<std::string> trajectoryNames() { return {"circle", "figure8", "excursion", "corridor_laps"}; }

bool isBuiltinTrajectory(const std::string& name) {
  const auto n = trajectoryNames();
  return std::find(n.begin(), n.end(), name) != n.end();
}

std::string trajectoryDescription(const std::string& name) {
  if (name == "circle") return "circle (room): 1.5 m radius at 0.8 m/s looking outwards, 11.8 s per loop";
  if (name == "figure8") return "figure8 (room): 4 x 1.6 m figure eight looking ahead, 0.7-1.15 m/s, 14 s per loop";
  if (name == "excursion")
    return "excursion (room: 5-petal wander through the room, 0.6 m/s, ~20 s; ring scenes: one weaving lap "
           "of the corridor looking left and right, 0.8 m/s, ~45 s) returning to the start";
  if (name == "corridor_laps") return "corridor_laps (ring scenes): laps of the corridor at 1 m/s looking ahead, ~36 s per lap";
  return name + ": unknown";
}

SE3 poseFromYawPitchRoll(const Vec3& position, double yaw, double pitch, double roll) {
  const Mat3 R_world_body = (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(-pitch, Vec3::UnitY()) *
                             Eigen::AngleAxisd(roll, Vec3::UnitX()))
                                .toRotationMatrix();
  Mat3 R_body_cam;
  R_body_cam.col(0) = Vec3(0, -1, 0);  // camera x (right) = -body y
  R_body_cam.col(1) = Vec3(0, 0, -1);  // camera y (down)  = -body z
  R_body_cam.col(2) = Vec3(1, 0, 0);   // camera z (ahead) = body x
  return SE3(R_world_body * R_body_cam, position);
}

namespace {
constexpr double kTwoPi = 6.283185307179586;

class CircleTrajectory : public SynthTrajectory {
 public:
  explicit CircleTrajectory(double speed) : omega_(0.8 / 1.5 * speed) {}
  SE3 poseAt(double t) const override {
    const double th = omega_ * t;
    const Vec3 p(1.5 * std::cos(th), 1.5 * std::sin(th), 1.35 + 0.08 * std::sin(2 * th));
    const double yaw = th + M_PI / 2 - 0.7 + 0.15 * std::sin(3 * th);
    return poseFromYawPitchRoll(p, yaw, -0.05 + 0.05 * std::sin(2 * th + 1), 0.04 * std::sin(5 * th));
  }
  double period() const override { return kTwoPi / omega_; }
  std::string describe() const override { return "circle"; }

 private:
  double omega_;
};

class Figure8Trajectory : public SynthTrajectory {
 public:
  explicit Figure8Trajectory(double speed) : omega_(0.45 * speed) {}
  SE3 poseAt(double t) const override {
    const double f = omega_ * t;
    const Vec3 p(2.0 * std::sin(f), 0.8 * std::sin(2 * f), 1.3 + 0.1 * std::sin(f));
    const double vx = 2.0 * std::cos(f), vy = 1.6 * std::cos(2 * f);
    const double yaw = std::atan2(vy, vx) + 0.1 * std::sin(3 * f);
    return poseFromYawPitchRoll(p, yaw, -0.04 + 0.05 * std::sin(2 * f), 0.05 * std::sin(3 * f + 0.5));
  }
  double period() const override { return kTwoPi / omega_; }
  std::string describe() const override { return "figure8"; }

 private:
  double omega_;
};

/// Room excursion: a 5-petal closed curve through most of the room.
class RoomExcursion : public SynthTrajectory {
 public:
  explicit RoomExcursion(double speed) : omega_(kTwoPi / 20.0 * speed) {}
  SE3 poseAt(double t) const override {
    const double th = omega_ * t;
    const double r = 1.45 + 0.4 * std::sin(5 * th);
    const Vec3 p(1.2 * r * std::cos(th), 0.78 * r * std::sin(th), 1.35 + 0.3 * std::sin(2 * th));
    const double yaw = th + M_PI / 2 - 0.8 + 0.5 * std::sin(3 * th);
    return poseFromYawPitchRoll(p, yaw, -0.1 * std::sin(2 * th), 0.05 * std::sin(4 * th + 1));
  }
  double period() const override { return kTwoPi / omega_; }
  std::string describe() const override { return "excursion (room)"; }

 private:
  double omega_;
};

/// Closed smooth centre line of the ring corridor: the squircle x^8 + y^8 = r^8, by arc length.
class Squircle {
 public:
  explicit Squircle(double r) : r_(r) {
    const int n = 20000;
    theta_.resize(n + 1);
    s_.resize(n + 1);
    Eigen::Vector2d prev = at(-M_PI / 2);
    double acc = 0;
    for (int i = 0; i <= n; ++i) {
      const double th = -M_PI / 2 + kTwoPi * i / n;
      const Eigen::Vector2d p = at(th);
      acc += (p - prev).norm();
      prev = p;
      theta_[static_cast<size_t>(i)] = th;
      s_[static_cast<size_t>(i)] = acc;
    }
    length_ = acc;
  }
  double length() const { return length_; }
  Eigen::Vector2d at(double th) const {
    const double c = std::cos(th), s = std::sin(th);
    const double k = std::pow(std::pow(c, 8) + std::pow(s, 8), 1.0 / 8.0);
    return r_ * Eigen::Vector2d(c, s) / k;
  }
  /// Angle parameter at arc length s (wrapped to one lap).
  double thetaAt(double s) const {
    s = std::fmod(s, length_);
    if (s < 0) s += length_;
    const auto it = std::upper_bound(s_.begin(), s_.end(), s);
    const size_t i = static_cast<size_t>(std::clamp<long>(it - s_.begin(), 1, static_cast<long>(s_.size()) - 1));
    const double a = (s - s_[i - 1]) / (s_[i] - s_[i - 1]);
    return theta_[i - 1] + a * (theta_[i] - theta_[i - 1]);
  }
  /// Unit tangent (direction of increasing theta) at theta.
  Eigen::Vector2d tangent(double th) const { return (at(th + 1e-6) - at(th - 1e-6)).normalized(); }

 private:
  double r_, length_ = 0;
  std::vector<double> theta_, s_;
};

class CorridorLaps : public SynthTrajectory {
 public:
  CorridorLaps(double r, double speed, bool weave)
      : path_(r), v_((weave ? 0.8 : 1.0) * speed), weave_(weave) {
    const double L = path_.length();
    k_ = std::max(1.0, std::round(L / 9.0));  // whole oscillations per lap: periodic
  }
  SE3 poseAt(double t) const override {
    const double L = path_.length();
    const double s = v_ * t;
    const double th = path_.thetaAt(s);
    const double ph = kTwoPi * s / L;  // lap phase
    const Eigen::Vector2d c = path_.at(th), tg = path_.tangent(th);
    const Eigen::Vector2d inward(-tg.y(), tg.x());  // left of the direction of travel (CCW)
    double lateral = 0, yaw_off = 0.1 * std::sin(k_ * ph), z = 1.4 + 0.05 * std::sin(2 * k_ * ph);
    if (weave_) {
      lateral = 0.1 + 0.3 * std::sin(3 * k_ * ph / 2 + 0.0);
      yaw_off = 0.45 * std::sin(k_ * ph + 0.7);
      z = 1.35 + 0.15 * std::sin(2 * ph * 3);
    }
    const Eigen::Vector2d p = c + lateral * inward;
    const double yaw = std::atan2(tg.y(), tg.x()) + yaw_off;
    return poseFromYawPitchRoll(Vec3(p.x(), p.y(), z), yaw, 0.03 * std::sin(3 * ph * k_ / 2),
                                0.03 * std::sin(5 * ph));
  }
  double period() const override { return path_.length() / v_; }
  std::string describe() const override { return weave_ ? "excursion (ring)" : "corridor_laps"; }

 private:
  Squircle path_;
  double v_;
  bool weave_;
  double k_ = 1;
};
}  // namespace

std::unique_ptr<SynthTrajectory> makeBuiltinTrajectory(const TrajectoryOptions& o, const Scene& scene) {
  o.check();
  const std::string& n = o.name;
  if (!isBuiltinTrajectory(n)) throw InputError("trajectory '" + n + "': no such built-in trajectory or file");
  const bool room = scene.layout == "room";
  if (room) {
    if (n == "circle") return std::make_unique<CircleTrajectory>(o.speed);
    if (n == "figure8") return std::make_unique<Figure8Trajectory>(o.speed);
    if (n == "excursion") return std::make_unique<RoomExcursion>(o.speed);
    throw InputError("trajectory '" + n + "' does not fit scene '" + scene.name +
                     "' (use circle, figure8 or excursion)");
  }
  if (scene.layout == "ring") {
    const double r = 0.5 * (scene.ring_outer + scene.ring_inner);
    if (n == "corridor_laps") return std::make_unique<CorridorLaps>(r, o.speed, false);
    if (n == "excursion") return std::make_unique<CorridorLaps>(r, o.speed, true);
    throw InputError("trajectory '" + n + "' does not fit scene '" + scene.name +
                     "' (use corridor_laps or excursion)");
  }
  throw InputError("trajectory '" + n + "': scene '" + scene.name + "' has no built-in trajectories");
}

}  // namespace dsmloop::synth
