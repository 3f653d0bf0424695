// Built-in trajectories: closed, smooth, realistic speeds, away from the walls, looking at
// surfaces. Trajectory files: resampled and fitted into the scene.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;

namespace {
struct Case {
  const char* scene;
  const char* traj;
};

double angleBetween(const SE3& a, const SE3& b) { return so3Log(a.quat().conjugate() * b.quat()).norm(); }
}  // namespace

class BuiltinTrajectory : public ::testing::TestWithParam<Case> {};

TEST_P(BuiltinTrajectory, IsClosedSmoothAndInsideTheScene) {
  const Case c = GetParam();
  SceneOptions so;
  so.name = c.scene;
  so.texture_size = 256;
  const Scene scene = buildScene(so, 1);
  TrajectoryOptions to;
  to.name = c.traj;
  const auto traj = makeBuiltinTrajectory(to, scene);
  const double T = traj->period();
  ASSERT_GT(T, 5.0);
  ASSERT_LT(T, 120.0);
  // Closed loop: the pose after one period is the start pose.
  EXPECT_LT((traj->poseAt(T).translation() - traj->poseAt(0).translation()).norm(), 1e-6);
  EXPECT_LT(angleBetween(traj->poseAt(T), traj->poseAt(0)), 1e-6);
  const double dt = 0.05;
  double min_clear = 1e9, max_speed = 0, min_speed = 1e9, max_rate = 0, max_tilt = 0, path = 0, min_view = 1e9;
  for (double t = 0; t < T; t += dt) {
    const SE3 a = traj->poseAt(t), b = traj->poseAt(t + dt);
    const double v = (b.translation() - a.translation()).norm() / dt;
    path += v * dt;
    max_speed = std::max(max_speed, v);
    min_speed = std::min(min_speed, v);
    max_rate = std::max(max_rate, angleBetween(a, b) / dt);
    min_clear = std::min(min_clear, scene.distanceToGeometry(a.translation()));
    // Roll and pitch: the camera's x axis (right) stays nearly horizontal, its optical axis too.
    const Mat3 R = a.rotation();
    max_tilt = std::max({max_tilt, std::abs(std::asin(R(2, 0))), std::abs(std::asin(R(2, 2)))});
    // Looking at a surface, not too close.
    const auto hit = scene.intersect(a.translation(), R.col(2));
    ASSERT_TRUE(hit.has_value()) << "looking into nothing at t = " << t;
    min_view = std::min(min_view, hit->t);
  }
  EXPECT_GE(min_clear, 0.5) << c.traj << " in " << c.scene;
  EXPECT_GE(min_view, 0.8);
  EXPECT_LE(max_speed, 1.6);
  EXPECT_GE(min_speed, 0.3);
  EXPECT_LE(max_rate, 1.6);  // rad/s
  EXPECT_LE(max_tilt, 0.3);  // rad (about 17 degrees)
  EXPECT_GT(path, 5.0);
  // Smooth: accelerations stay bounded (no jumps in velocity).
  double max_acc = 0;
  for (double t = dt; t < T; t += dt) {
    const Vec3 p0 = traj->poseAt(t - dt).translation(), p1 = traj->poseAt(t).translation(),
               p2 = traj->poseAt(t + dt).translation();
    max_acc = std::max(max_acc, (p2 - 2 * p1 + p0).norm() / (dt * dt));
  }
  EXPECT_LT(max_acc, 3.0);  // m/s^2
}

INSTANTIATE_TEST_SUITE_P(All, BuiltinTrajectory,
                         ::testing::Values(Case{"room", "circle"}, Case{"room", "figure8"}, Case{"room", "excursion"},
                                           Case{"corridor", "corridor_laps"}, Case{"corridor", "excursion"},
                                           Case{"aliasing", "corridor_laps"}, Case{"aliasing", "excursion"}),
                         [](const auto& info) { return std::string(info.param.scene) + "_" + info.param.traj; });

TEST(SynthTrajectory, CorridorLapsGoesAroundTheRing) {
  SceneOptions so;
  so.name = "corridor";
  so.texture_size = 256;
  const Scene scene = buildScene(so, 1);
  TrajectoryOptions to;
  to.name = "corridor_laps";
  const auto traj = makeBuiltinTrajectory(to, scene);
  // A lap visits all four sides: the heading turns by 2 pi in total.
  double turned = 0;
  const double T = traj->period();
  for (double t = 0; t < T; t += 0.1) {
    const Vec3 a = traj->poseAt(t).rotation().col(2), b = traj->poseAt(t + 0.1).rotation().col(2);
    turned += std::atan2(a.x() * b.y() - a.y() * b.x(), a.x() * b.x() + a.y() * b.y());
  }
  EXPECT_NEAR(turned, 2 * M_PI, 0.05);
  EXPECT_NEAR(T, 35.9, 0.5);  // the squircle centre line at 1 m/s
}

TEST(SynthTrajectory, WrongSceneOrNameIsAnInputError) {
  SceneOptions so;
  so.name = "corridor";
  so.texture_size = 256;
  const Scene corridor = buildScene(so, 1);
  TrajectoryOptions to;
  to.name = "circle";
  EXPECT_THROW(makeBuiltinTrajectory(to, corridor), InputError);
  to.name = "no_such_thing";
  EXPECT_THROW(makeTrajectory(to, corridor), InputError);
  to.speed = -1;
  EXPECT_THROW(to.check(), InputError);
}

TEST(SynthTrajectory, FileIsResampledAndFittedIntoTheRoom) {
  const std::string file = std::string(DSMLOOP_SHARED_DATA) + "/reference/euroc_groundtruth_tum/V1_01_easy.txt";
  if (!std::filesystem::exists(file)) GTEST_SKIP() << "shared data not available: " << file;
  SceneOptions so;
  so.texture_size = 256;
  const Scene room = buildScene(so, 1);
  TrajectoryOptions to;
  to.name = file;
  to.file_frame = "camera";
  const auto traj = loadTrajectoryFile(to, room);
  to.file_frame = "euroc_body";
  const auto traj_cam0 = loadTrajectoryFile(to, room);
  to.file_frame = "auto";  // EuRoC body poses are recognised: camera 'down' is the world's -z
  const auto traj_auto = loadTrajectoryFile(to, room);
  EXPECT_NE(traj_auto->describe().find("as euroc_body"), std::string::npos) << traj_auto->describe();
  EXPECT_LT(traj_cam0->poseAt(30.0).rotation().col(1).z(), -0.5);
  const Trajectory raw = readTrajectory(file);
  EXPECT_NEAR(traj->duration(), nsToSec(raw.t_ns.back() - raw.t_ns.front()), 1e-9);
  // Inside the free region at all times.
  for (double t = 0; t <= traj->duration(); t += 0.5) {
    const Vec3 p = traj->poseAt(t).translation();
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(p[k], room.free_lo[k] - 1e-9);
      EXPECT_LE(p[k], room.free_hi[k] + 1e-9);
    }
  }
  // The motion is the file's: relative rotations between samples are kept exactly, relative
  // translations up to the (uniform) fitting scale.
  const size_t i = 100, j = 700;
  const SE3 a = traj->poseAt(nsToSec(raw.t_ns[i] - raw.t_ns[0])), b = traj->poseAt(nsToSec(raw.t_ns[j] - raw.t_ns[0]));
  EXPECT_LT(angleBetween(raw.T_world_cam[i].inverse() * raw.T_world_cam[j], a.inverse() * b) , 1e-6);
  const double scale = (b.translation() - a.translation()).norm() /
                       (raw.T_world_cam[j].translation() - raw.T_world_cam[i].translation()).norm();
  EXPECT_GT(scale, 0.1);
  EXPECT_LE(scale, 1.0 + 1e-9);
  // euroc_body: the camera is body * T_BS (same rotation offset at every time).
  const Quat d0 = traj->poseAt(1.0).quat().conjugate() * traj_cam0->poseAt(1.0).quat();
  const Quat d1 = traj->poseAt(50.0).quat().conjugate() * traj_cam0->poseAt(50.0).quat();
  EXPECT_GT(so3Log(d0).norm(), 1.0);  // cam0 is turned by ~90 degrees against the IMU
  EXPECT_LT(so3Log(d0.conjugate() * d1).norm(), 1e-6);
}

TEST(SynthTrajectory, TooShortFileIsAnInputError) {
  synth_test::TempDir dir("traj");
  const std::string file = (dir.path / "short.txt").string();
  std::ofstream(file) << "0.0 0 0 1.2 0 0 0 1\n1.0 0.5 0 1.2 0 0 0 1\n";
  SynthOptions o = synth_test::fastOptions();
  o.trajectory.name = file;
  o.frames = 21;  // 1 s at 20 Hz: frame 20 is at t = 1.0, still inside
  EXPECT_NO_THROW(Synthesizer{o});
  o.frames = 22;
  EXPECT_THROW(Synthesizer{o}, InputError);
  std::ofstream(file) << "0.0 0 0 1.2 0 0 0\n";
  o.frames = 2;
  EXPECT_THROW(Synthesizer{o}, InputError);
}
