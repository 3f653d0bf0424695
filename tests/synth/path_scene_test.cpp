// Scenes built around a trajectory file (the hall), trajectory files without timestamps or with
// another "up" (KITTI), whole-length sequences (frames 0), and stereo rendering.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "dsmloop/io/dataset.h"
#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;
namespace fs = std::filesystem;

namespace {

/// A wandering drone-like flight through a 12 x 7 x 2 m volume (TUM file, 100 Hz, 40 s):
/// camera-to-world poses of a camera looking roughly along the direction of flight, level.
std::string writeFlight(const fs::path& dir) {
  const fs::path f = dir / "flight.txt";
  std::ofstream out(f);
  out.precision(12);
  for (int i = 0; i <= 4000; ++i) {
    const double t = i * 0.01;
    const Vec3 p(6.0 * std::sin(0.21 * t) + 3.0, 3.5 * std::sin(0.33 * t + 0.4), 1.0 + 1.0 * std::sin(0.17 * t));
    const Vec3 v(6.0 * 0.21 * std::cos(0.21 * t), 3.5 * 0.33 * std::cos(0.33 * t + 0.4), 0);
    const SE3 T = poseFromYawPitchRoll(p, std::atan2(v.y(), v.x()), 0.1 * std::sin(0.5 * t), 0.0);
    const Quat& q = T.quat();
    out << t << " " << p.x() << " " << p.y() << " " << p.z() << " " << q.x() << " " << q.y() << " " << q.z() << " "
        << q.w() << "\n";
  }
  return f.string();
}

double minClearance(const Synthesizer& s) {
  double d = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < s.size(); ++k) d = std::min(d, s.scene().distanceToGeometry(s.pose(k).translation()));
  return d;
}

SynthOptions hallOptions(const std::string& trajectory) {
  SynthOptions o = synth_test::fastOptions("hall", trajectory);
  o.frames = 0;
  return o;
}

}  // namespace

TEST(SynthHall, FitsTheWholePathWithClearance) {
  synth_test::TempDir dir("hall");
  const SynthOptions o = hallOptions(writeFlight(dir.path));
  const Synthesizer s(o);
  // frames 0: every frame the 40 s file covers at 20 Hz.
  EXPECT_EQ(s.size(), 801u);
  EXPECT_GE(minClearance(s), o.scene.clearance_m);
  // True size: the path is not fitted or shrunk (the 12 m swing is there) ...
  double xmin = 1e9, xmax = -1e9;
  for (size_t k = 0; k < s.size(); ++k) {
    xmin = std::min(xmin, s.pose(k).translation().x());
    xmax = std::max(xmax, s.pose(k).translation().x());
  }
  EXPECT_NEAR(xmax - xmin, 12.0, 0.1);
  // ... the walls stand margin_m beyond it, and the hall is furnished inside (objects closer to
  // the path than the walls: the camera sees texture at several depths).
  double wall_lo = 1e9, wall_hi = -1e9;
  int objects_inside = 0;
  for (const Quad& q : s.scene().quads()) {
    for (double a : {0.0, 1.0})
      for (double b : {0.0, 1.0}) {
        wall_lo = std::min(wall_lo, q.point(a, b).x());
        wall_hi = std::max(wall_hi, q.point(a, b).x());
      }
    const Vec3 c = q.point(0.5, 0.5);
    if (c.x() > xmin && c.x() < xmax && std::abs(q.normal().z()) < 0.5) ++objects_inside;
  }
  EXPECT_NEAR(wall_lo, xmin - o.scene.margin_m, 1e-6);
  EXPECT_NEAR(wall_hi, xmax + o.scene.margin_m, 1e-6);
  EXPECT_GT(objects_inside, 20);
  // Every view sees something (a closed hall) and is neither black nor saturated.
  for (size_t k : {size_t{0}, s.size() / 3, s.size() - 1}) {
    const RenderedFrame f = s.renderFrame(k);
    EXPECT_EQ(cv::countNonZero(f.quad_id < 0), 0) << "frame " << k;
    const double mean = cv::mean(f.image)[0];
    EXPECT_GT(mean, 50) << "frame " << k;
    EXPECT_LT(mean, 200) << "frame " << k;
  }
}

TEST(SynthHall, RendersWhatTheBruteForceRayCastSees) {
  // The hierarchical culling (image, groups of tiles, tiles) must never drop a visible quad.
  synth_test::TempDir dir("hall_bf");
  const Synthesizer s(hallOptions(writeFlight(dir.path)));
  const CameraCalibration calib = s.calibration();
  int n = 0, mismatch = 0;
  for (size_t k : {size_t{40}, size_t{400}, size_t{700}}) {
    const SE3 T = s.pose(k);
    const RenderedFrame f = s.renderAt(T);
    for (int y = 3; y < f.depth.rows; y += 11)
      for (int x = 1; x < f.depth.cols; x += 11) {
        const Vec3 ray = calib.unprojectDistorted(Vec2(x, y)).normalized();
        const auto hit = s.scene().intersect(T.translation(), T.rotation() * ray);
        ASSERT_TRUE(hit.has_value());
        ++n;
        if (f.quad_id.at<int>(y, x) != hit->quad) ++mismatch;  // ties at shared edges only
      }
  }
  EXPECT_GT(n, 7000);
  EXPECT_LE(mismatch, n / 500);
}

TEST(SynthHall, EurocTrajectoriesAtTrueSizeKeepClear) {
  const fs::path dir = fs::path(DSMLOOP_SHARED_DATA) / "reference" / "euroc_groundtruth_tum";
  if (!fs::is_directory(dir)) GTEST_SKIP() << "shared data not available: " << dir;
  int checked = 0;
  for (const char* name : {"MH_01_easy", "MH_02_easy", "MH_03_medium", "MH_04_difficult", "MH_05_difficult",
                           "V1_01_easy", "V1_02_medium", "V1_03_difficult", "V2_01_easy", "V2_02_medium",
                           "V2_03_difficult"}) {
    const Synthesizer s(hallOptions((dir / (std::string(name) + ".txt")).string()));
    EXPECT_GE(minClearance(s), s.options().scene.clearance_m) << name;
    EXPECT_GT(s.size(), 1500u) << name << ": the whole flight";
    ++checked;
  }
  EXPECT_EQ(checked, 11);
}

TEST(SynthHall, NeedsATrajectoryFile) {
  SynthOptions o = synth_test::fastOptions("hall", "circle");
  EXPECT_THROW(Synthesizer{o}, InputError);
  o.frames = 0;  // the whole of a built-in (endless) trajectory is no length
  o.scene.name = "room";
  EXPECT_THROW(o.check(), InputError);
}

TEST(SynthTrajectory, KittiPosesFileIsTimedByIndexAndTurnedUpright) {
  // KITTI: 3x4 camera-to-world rows, world = first camera (y down), no timestamps. A car driving
  // forward (+z of the KITTI world) at 10 m/s, level: in the renderer's z-up world the camera's
  // image 'down' (y) must point along -z and the motion stay horizontal.
  synth_test::TempDir dir("kitti");
  const fs::path f = dir.path / "poses.txt";
  {
    std::ofstream out(f);
    for (int i = 0; i < 50; ++i) out << "1 0 0 0 0 1 0 0 0 0 1 " << i * 1.0 << "\n";
  }
  SynthOptions o = synth_test::fastOptions("room", f.string());
  o.trajectory.fit = false;
  o.frames = 0;
  o.camera.rate_hz = 10;
  const Synthesizer s(o);
  EXPECT_EQ(s.size(), 50u);  // 49 intervals of 0.1 s at index_rate_hz 10
  const SE3 a = s.pose(0), b = s.pose(10);
  EXPECT_NEAR((b.translation() - a.translation()).norm(), 10.0, 1e-9);
  EXPECT_NEAR(b.translation().z() - a.translation().z(), 0.0, 1e-9);
  EXPECT_NEAR(a.rotation().col(1).z(), -1.0, 1e-9);  // camera y (down in the image) is world -z
}

TEST(SynthStereo, PointsProjectIntoBothImagesWhereTheCamerasPredict) {
  SynthOptions o = synth_test::fastOptions("room", "figure8");
  o.stereo.enabled = true;
  const Synthesizer s(o);
  ASSERT_EQ(s.cameras(), 2);
  // EuRoC's rig: cam1 about 11 cm to the right of cam0.
  EXPECT_NEAR(s.T_cam0_cam1().translation().x(), 0.110, 0.002);
  const CameraCalibration c0 = s.calibration(0), c1 = s.calibration(1);
  for (size_t k : {size_t{0}, size_t{4}}) {
    const RenderedFrame f0 = s.renderFrame(k, 0), f1 = s.renderFrame(k, 1);
    int n = 0, same_surface = 0;
    std::vector<double> depth_err;
    for (int y = 40; y < f0.depth.rows - 40; y += 23)
      for (int x = 60; x < f0.depth.cols - 60; x += 23) {
        const float z0 = f0.depth.at<float>(y, x);
        if (z0 <= 0) continue;
        const Vec3 p_c0 = c0.unprojectDistorted(Vec2(x, y)) * z0;  // the ray has z = 1
        const Vec3 p_c1 = s.T_cam0_cam1().inverse() * p_c0;
        if (p_c1.z() < 0.1) continue;
        const Vec2 uv = c1.projectDistorted(p_c1);
        const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
        if (u < 0 || v < 0 || u >= f1.depth.cols || v >= f1.depth.rows) continue;
        ++n;
        // Same surface, same depth (up to the rounding of the pixel position; occlusion edges aside).
        if (s.scene().quads()[static_cast<size_t>(f1.quad_id.at<int>(v, u))].surface !=
            s.scene().quads()[static_cast<size_t>(f0.quad_id.at<int>(y, x))].surface)
          continue;
        ++same_surface;
        depth_err.push_back(std::abs(f1.depth.at<float>(v, u) - p_c1.z()) / p_c1.z());
      }
    EXPECT_GT(n, 300);
    EXPECT_GT(same_surface, 0.95 * n);
    // Half a pixel of rounding on surfaces seen at a grazing angle moves the depth by up to ~1 %;
    // a wrong extrinsic or intrinsic moves all of them.
    std::sort(depth_err.begin(), depth_err.end());
    EXPECT_LT(depth_err[depth_err.size() / 2], 0.002);
    EXPECT_LT(depth_err[depth_err.size() * 95 / 100], 0.01);
    // The two images differ (another viewpoint), the same exposure.
    EXPECT_GT(cv::norm(f0.image, f1.image, cv::NORM_L1) / f0.image.total(), 3.0);
  }
}

TEST(SynthStereo, DatasetHasBothCamerasAndTheReaderPosesCam1) {
  SynthOptions o = synth_test::fastOptions("room", "figure8");
  o.stereo.enabled = true;
  o.frames = 3;
  synth_test::TempDir dir("stereo");
  const SynthResult r = renderDataset(o, dir.path.string());
  EXPECT_EQ(r.cameras, 2);
  for (int cam : {0, 1}) {
    DatasetOptions d;
    d.camera = cam;
    const auto ds = openDataset(dir.path.string(), d);
    ASSERT_EQ(ds->size(), 3u);
    const auto gt = ds->groundTruth();
    ASSERT_TRUE(gt.has_value());
    const Synthesizer s(o);
    for (size_t k = 0; k < 3; ++k) {
      const SE3 expect = cam == 0 ? s.pose(k) : s.pose(k) * s.T_cam0_cam1();
      EXPECT_LT((gt->T_world_cam[k].translation() - expect.translation()).norm(), 1e-7) << "cam " << cam;
      EXPECT_LT((gt->T_world_cam[k].rotation() - expect.rotation()).norm(), 1e-7) << "cam " << cam;
    }
  }
  // A KITTI-sized camera gets the baseline rig: 0.54 m to the right, same intrinsics.
  SynthOptions k = o;
  k.camera.width = 620;
  k.camera.height = 188;
  k.camera.fx = k.camera.fy = 359.4;
  k.camera.cx = 303.6;
  k.camera.cy = 92.6;
  k.camera.distortion.clear();
  const Synthesizer ks(k);
  EXPECT_NEAR(ks.T_cam0_cam1().translation().x(), 0.54, 1e-12);
  EXPECT_EQ(ks.camera(1).options().fx, k.camera.fx);
}
