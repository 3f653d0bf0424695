// The street scene: built once from a driving path with revisits and crossings; clearance, road
// under the camera, open corridor, identical revisits, buildings on both sides; KITTI 00.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <mutex>

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>

#include "dsmloop/synth/renderer.h"
#include "dsmloop/synth/scene.h"
#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;

namespace {

constexpr double kCam = 1.65;

/// Camera pose at p looking along the horizontal direction d (x right, y down, z forward).
SE3 carPose(const Eigen::Vector2d& p, const Eigen::Vector2d& d) {
  const Vec3 z(d.x(), d.y(), 0), y(0, 0, -1);
  Mat3 R;
  R.col(0) = y.cross(z);
  R.col(1) = y;
  R.col(2) = z;
  return SE3(R, Vec3(p.x(), p.y(), kCam));
}

/// A 120 x 80 m block (corners rounded, radius 12 m) driven counter-clockwise from (60, 0).
Eigen::Vector2d lapPoint(double s, Eigen::Vector2d* dir) {
  const double W = 120, Hh = 80, r = 12;
  const double a = W - 2 * r, b = Hh - 2 * r, q = 0.5 * M_PI * r;
  const double L = 2 * a + 2 * b + 4 * q;
  s = std::fmod(std::fmod(s, L) + L, L);
  // Start in the middle of the bottom edge.
  s += 0.5 * a;
  if (s >= L) s -= L;
  const double seg[8] = {a, q, b, q, a, q, b, q};
  const Eigen::Vector2d start[4] = {{r, 0}, {W, r}, {W - r, Hh}, {0, Hh - r}};
  const Eigen::Vector2d dirs[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};
  for (int k = 0; k < 8; ++k) {
    if (s <= seg[k] || k == 7) {
      const int e = k / 2;
      if (k % 2 == 0) {
        *dir = dirs[e];
        return start[e] + s * dirs[e];
      }
      const Eigen::Vector2d p0 = start[e] + seg[k - 1] * dirs[e];
      const Eigen::Vector2d nl(-dirs[e].y(), dirs[e].x());
      const Eigen::Vector2d c = p0 + r * nl;
      const double t = s / r;
      *dir = std::cos(t) * dirs[e] + std::sin(t) * nl;
      return c - r * std::cos(t) * nl + r * std::sin(t) * dirs[e];
    }
    s -= seg[k];
  }
  return {};
}

/// A small wide pinhole camera (320 x 120, 82 degrees across), cheap to render.
SynthCameraOptions smallCamera() {
  SynthCameraOptions co;
  co.width = 320;
  co.height = 120;
  co.fx = co.fy = 185;
  co.cx = 159.5;
  co.cy = 59.5;
  co.distortion = {};
  return co;
}

double lapLength() { return 2 * 96 + 2 * 56 + 4 * 0.5 * M_PI * 12; }

/// The test drive: a crossing street (x = 60, y from -60 to 140, crossing the block's bottom and
/// top streets), then `laps` laps of the block, one pose per metre (a jump between the two).
std::vector<SE3> testDrive(int laps, std::vector<int>* straight = nullptr) {
  std::vector<SE3> path;
  for (double y = -60; y <= 140; y += 1.0) path.push_back(carPose({60, y}, {0, 1}));
  const int n = static_cast<int>(std::floor(laps * lapLength()));
  for (int k = 0; k < n; ++k) {
    Eigen::Vector2d d;
    const Eigen::Vector2d p = lapPoint(k, &d);
    path.push_back(carPose(p, d));
  }
  if (straight) {
    // Straight samples away from the corners and the crossings.
    auto in = [](double v, double a, double b) { return v > a && v < b; };
    for (size_t i = 0; i < path.size(); ++i) {
      const Vec3 p = path[i].translation();
      bool ok;
      if (i < 201) ok = in(p.y(), -45, -15) || in(p.y(), 15, 65) || in(p.y(), 95, 125);
      else if (std::abs(p.y()) < 1e-6 || std::abs(p.y() - 80) < 1e-6) ok = in(p.x(), 25, 48) || in(p.x(), 72, 95);
      else if (std::abs(p.x()) < 1e-6 || std::abs(p.x() - 120) < 1e-6) ok = in(p.y(), 25, 55);
      else ok = false;
      if (ok) straight->push_back(static_cast<int>(i));
    }
  }
  return path;
}

SceneOptions streetOptions() {
  SceneOptions o;
  o.name = "street";
  o.texture_size = 256;
  o.texel_m = 0.01;
  o.use_photos = false;
  return o;
}

}  // namespace

TEST(StreetTest, ClearRoadUnderCameraOpenCorridorBuildingsBothSides) {
  std::vector<int> straight;
  const std::vector<SE3> path = testDrive(2, &straight);
  const SceneOptions o = streetOptions();
  const Scene scene = buildScene(o, 1, path);
  ASSERT_GT(scene.quads().size(), 1000u);
  EXPECT_EQ(scene.layout, "path");
  std::atomic<int> too_close{0}, no_road{0}, blocked{0};
  std::mutex mu;
  double min_clear = 1e9;
  tbb::parallel_for(size_t{0}, path.size(), [&](size_t k) {
    const Vec3 c = path[k].translation();
    const double d = scene.distanceToGeometry(c);
    {
      std::lock_guard<std::mutex> lock(mu);
      min_clear = std::min(min_clear, d);
    }
    if (d < o.clearance_m) ++too_close;
    // The road right under the camera, 1.65 m down, facing up.
    const auto hit = scene.intersect(c, -Vec3::UnitZ());
    if (!hit || std::abs(hit->t - kCam) > 0.05 || scene.quads()[static_cast<size_t>(hit->quad)].normal().z() < 0.99)
      ++no_road;
    // Nothing stands in the driving corridor: at camera height and 1 m above it, every surface
    // (the road below included) is more than 1 m away.
    if (d <= 1.0 || scene.distanceToGeometry(c + Vec3(0, 0, 1.0)) <= 1.0) ++blocked;
  });
  EXPECT_EQ(too_close.load(), 0) << "closest approach " << min_clear << " m";
  EXPECT_GE(min_clear, o.clearance_m);
  EXPECT_EQ(no_road.load(), 0);
  EXPECT_EQ(blocked.load(), 0);
  // Buildings on both sides: horizontal rays left and right hit something within 30 m.
  ASSERT_GT(straight.size(), 100u);
  int both = 0;
  for (int i : straight) {
    const SE3& T = path[static_cast<size_t>(i)];
    const Vec3 right = T.rotation().col(0);
    const auto l = scene.intersect(T.translation(), -right), r = scene.intersect(T.translation(), right);
    if (l && l->t < 30 && r && r->t < 30) ++both;
  }
  EXPECT_GE(both, static_cast<int>(0.8 * straight.size())) << both << " of " << straight.size();
  // Looking ahead along a straight street, the first surface is far (no facade across the road).
  int near_ahead = 0;
  for (int i : straight) {
    const SE3& T = path[static_cast<size_t>(i)];
    const auto h = scene.intersect(T.translation(), T.rotation().col(2));
    if (h && h->t < 15) ++near_ahead;
  }
  EXPECT_EQ(near_ahead, 0);
}

TEST(StreetTest, RevisitsAddNothingAndLookTheSame) {
  // The second lap adds no geometry: the street network is built once.
  const SceneOptions o = streetOptions();
  const std::vector<SE3> one = testDrive(1), two = testDrive(2);
  const Scene a = buildScene(o, 3, one), b = buildScene(o, 3, two);
  ASSERT_EQ(a.quads().size(), b.quads().size());
  for (size_t i = 0; i < a.quads().size(); ++i) {
    ASSERT_LT((a.quads()[i].origin - b.quads()[i].origin).norm(), 1e-6) << i;
    ASSERT_LT((a.quads()[i].edge_u - b.quads()[i].edge_u).norm(), 1e-6) << i;
  }
  // The same place on both laps: the same image.
  const SynthCameraOptions co = smallCamera();
  const SynthCamera cam(co);
  const Renderer rb(b, cam);
  const size_t first = 201 + 30, second = first + static_cast<size_t>(std::floor(lapLength()));
  // (one pose per metre: the second lap's pose is the first's shifted by a fraction of a metre)
  Eigen::Vector2d d;
  const Eigen::Vector2d p = lapPoint(30, &d);
  const SE3 T = carPose(p, d);
  EXPECT_LT((two[first].translation() - T.translation()).norm(), 1e-9);
  EXPECT_LT((two[second].translation() - T.translation()).norm(), 1.0);
  const RenderedFrame f1 = rb.render(two[first]), f2 = rb.render(T);
  EXPECT_EQ(cv::norm(f1.image, f2.image, cv::NORM_INF), 0.0);
  // ... and the rendered view is a street: not empty, not uniform.
  cv::Scalar mean, sd;
  cv::meanStdDev(f1.image, mean, sd);
  EXPECT_GT(sd[0], 10.0);
}

TEST(StreetTest, RendersWhatTheBruteForceRayCastSees) {
  // The renderer skips whole clusters of quads outside the image's cone (a street has hundreds
  // of 16 m cells): it must never drop a visible quad, whichever way the camera looks (along the
  // street, sideways into facades, up at the sky, down at the road, back over the shoulder).
  const SceneOptions o = streetOptions();
  const Scene scene = buildScene(o, 2, testDrive(1));
  ASSERT_GT(scene.quads().size(), 1000u);
  const SynthCameraOptions co = smallCamera();
  const SynthCamera cam(co);
  const Renderer renderer(scene, cam);
  // Compared by depth: the street's ground and road pieces overlap where streets meet (coplanar,
  // the same surface mapped by world position), so which of them wins a pixel is a tie.
  int n = 0, wrong = 0, ties = 0, hits = 0;
  Eigen::Vector2d d;
  for (double s : {5.0, 47.0, 130.0, 210.0}) {
    const Eigen::Vector2d p = lapPoint(s, &d);
    const SE3 ahead = carPose(p, d);
    for (const Vec3& turn : {Vec3(0, 0, 0), Vec3(0, 1.3, 0), Vec3(0, -2.2, 0), Vec3(0, M_PI, 0), Vec3(0.9, 0, 0),
                             Vec3(-0.7, 0.4, 0.3)}) {
      const SE3 T = ahead * SE3(so3Exp(turn), Vec3::Zero());
      const RenderedFrame f = renderer.render(T);
      for (int y = 2; y < co.height; y += 5)
        for (int x = 1; x < co.width; x += 5) {
          const float* r = cam.ray(x, y);
          const Vec3 ray(r[0], r[1], r[2]);
          const auto hit = scene.intersect(T.translation(), T.rotation() * ray);
          const int id = f.quad_id.at<int>(y, x);
          ++n;
          hits += hit.has_value();
          if (!hit || id < 0) {
            wrong += hit.has_value() != (id >= 0);
            continue;
          }
          const double z = hit->t * ray.z(), dz = std::abs(f.depth.at<float>(y, x) - z);
          if (dz > 1e-4 * z + 1e-5) ++wrong;
          else ties += id != hit->quad;
        }
    }
  }
  std::printf("%d rays, %d hits, %d other quads at the same depth, %d wrong\n", n, hits, ties, wrong);
  EXPECT_GT(n, 30000);
  EXPECT_GT(hits, n / 2);
  EXPECT_LE(wrong, n / 2000);
}

TEST(StreetTest, Kitti00Clearance) {
  const std::string file = std::string(DSMLOOP_SHARED_DATA) + "/reference/evo/KITTI_00_gt.txt";
  if (!std::filesystem::is_regular_file(file)) GTEST_SKIP() << "no " << file;
  SynthOptions o = synth_test::fastOptions("street", file);
  o.scene.use_photos = false;
  o.frames = 0;
  o.camera.width = 1241;
  o.camera.height = 376;
  o.camera.fx = o.camera.fy = 718.856;
  o.camera.cx = 607.1928;
  o.camera.cy = 185.2157;
  o.camera.rate_hz = 10;
  o.camera.distortion = {};
  const Synthesizer s(o);
  ASSERT_EQ(s.size(), 4541u);
  const Scene& scene = s.scene();
  std::atomic<int> bad{0}, no_road{0};
  std::vector<double> dist(s.size());
  // Every second pose (0.1 m apart at most at KITTI's speeds; the exact check of 68k quads for all
  // 4541 poses takes too long for a unit test).
  std::fill(dist.begin(), dist.end(), 1e9);
  tbb::parallel_for(size_t{0}, s.size(), [&](size_t k) {
    const Vec3 c = s.pose(k).translation();
    if (k % 2 == 1 && k + 1 != s.size()) return;
    dist[k] = scene.distanceToGeometry(c);
    if (dist[k] < o.scene.clearance_m) ++bad;
    const auto hit = scene.intersect(c, -Vec3::UnitZ());
    if (!hit || hit->t > 3.5) {
      ++no_road;
      std::printf("  pose %zu: no road below (%.2f)\n", k, hit ? hit->t : -1.0);
    }
  });
  const double least = *std::min_element(dist.begin(), dist.end());
  int shown = 0;
  for (size_t k = 0; k < s.size() && shown < 10; ++k)
    if (dist[k] < o.scene.clearance_m) {
      const Vec3 c = s.pose(k).translation();
      const auto hit = scene.intersect(c, -Vec3::UnitZ());
      std::printf("  pose %zu at (%.1f, %.1f, %.2f): clearance %.2f m, down %.2f m\n", k, c.x(), c.y(), c.z(), dist[k],
                  hit ? hit->t : -1.0);
      ++shown;
    }
  std::printf("KITTI 00 street: %zu quads, least clearance %.2f m\n", scene.quads().size(), least);
  EXPECT_EQ(bad.load(), 0) << "least clearance " << least;
  EXPECT_EQ(no_road.load(), 0);
}
