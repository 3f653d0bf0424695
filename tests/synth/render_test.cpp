// Rendering is correct to the pixel: points render where the camera model projects them, depth
// maps match the geometry, nearest surfaces win, textures are filtered.
#include <gtest/gtest.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;

namespace {

int flatTexture(Scene& s, float value) {
  return s.addTexture(Texture::fromImage(cv::Mat(8, 8, CV_32F, cv::Scalar(value)), 8));
}

/// Vertical wall at world x = x_wall facing -x (towards a camera at smaller x), uniform grey.
Quad wallFacingMinusX(double x_wall, double half, int tex) {
  Quad q;
  q.origin = Vec3(x_wall, half, -half);
  q.edge_u = Vec3(0, -2 * half, 0);
  q.edge_v = Vec3(0, 0, 2 * half);
  q.texture = tex;
  return q;
}

/// Camera at `c` looking along +x (world), with yaw/pitch offsets.
SE3 lookingAlongX(const Vec3& c, double yaw, double pitch) { return poseFromYawPitchRoll(c, yaw, pitch, 0.0); }

}  // namespace

TEST(SynthRender, MarkerRendersWhereTheCameraProjectsIt) {
  // A dark wall 3 m ahead with small bright square markers; each marker's intensity centroid in
  // the (distorted) image must be within 0.5 px of the projection of its centre.
  Scene scene;
  const int dark = flatTexture(scene, 0.1f), bright = flatTexture(scene, 0.9f);
  scene.addQuad(wallFacingMinusX(3.0, 20, dark));
  std::vector<Vec3> markers;
  for (double y : {-2.2, -1.0, 0.0, 0.7, 1.9})
    for (double z : {-1.3, -0.4, 0.5, 1.2}) {
      const Vec3 c(2.99, y + 0.013 * z, z + 0.021 * y);  // off the pixel grid
      Quad m = wallFacingMinusX(c.x(), 0.02, bright);
      m.origin = c + Vec3(0, 0.02, -0.02);
      scene.addQuad(m);
      markers.push_back(c);
    }
  scene.setAmbient(1.0);
  scene.finalize();
  const SynthCamera cam;
  const Renderer renderer(scene, cam);
  int checked = 0;
  for (const auto& [yaw, pitch] : std::vector<std::pair<double, double>>{{0.0, 0.0}, {0.12, -0.07}, {-0.2, 0.1}}) {
    const SE3 T_world_cam = lookingAlongX(Vec3(0, 0.05, 0.02), yaw, pitch);
    RealismOptions ideal;
    const RenderedFrame f = renderer.render(T_world_cam, ideal, 1.0, 0);
    cv::Mat irr = f.irradiance - 0.1;  // background to zero
    for (const Vec3& m : markers) {
      const Vec3 p_cam = T_world_cam.inverse() * m;
      const Vec2 uv = cam.projectDistorted(p_cam);
      if (uv.x() < 12 || uv.y() < 12 || uv.x() > cam.width() - 13 || uv.y() > cam.height() - 13) continue;
      double sw = 0, sx = 0, sy = 0;
      for (int y = static_cast<int>(uv.y()) - 10; y <= static_cast<int>(uv.y()) + 10; ++y)
        for (int x = static_cast<int>(uv.x()) - 10; x <= static_cast<int>(uv.x()) + 10; ++x) {
          const double w = std::max(0.f, irr.at<float>(y, x));
          sw += w;
          sx += w * x;
          sy += w * y;
        }
      ASSERT_GT(sw, 1.0) << "marker not visible at " << uv.transpose();
      EXPECT_LT((Vec2(sx / sw, sy / sw) - uv).norm(), 0.5) << "marker " << m.transpose();
      EXPECT_LT((Vec2(sx / sw, sy / sw) - uv).norm(), 0.1);
      ++checked;
    }
  }
  EXPECT_GE(checked, 40);
}

TEST(SynthRender, FrontoParallelWallHasConstantDepth) {
  // Camera at x = 0 looking along +x at a wall at x = 4: every pixel's z-depth is exactly 4.
  Scene scene;
  scene.addQuad(wallFacingMinusX(4.0, 30, flatTexture(scene, 0.5f)));
  scene.finalize();
  const SynthCamera cam;
  const Renderer renderer(scene, cam);
  const RenderedFrame f = renderer.render(lookingAlongX(Vec3(0, 0.3, -0.2), 0, 0));
  double worst = 0;
  for (int y = 0; y < f.depth.rows; ++y)
    for (int x = 0; x < f.depth.cols; ++x) worst = std::max(worst, std::abs(f.depth.at<float>(y, x) - 4.0));
  EXPECT_LT(worst, 1e-5);
}

TEST(SynthRender, DepthAndIdsMatchBruteForceIntersection) {
  // The tiled, culled float renderer against the scene's exact double-precision ray cast over
  // all quads, along the exact (io) rays of the pixels.
  const SynthOptions o = synth_test::fastOptions("room", "figure8");
  const Synthesizer s(o);
  const CameraCalibration calib = s.calibration();
  for (size_t k : {size_t{0}, size_t{3}}) {
    const SE3 T = s.trajectory().poseAt(1.7 * static_cast<double>(k) + 0.4);
    const RenderedFrame f = s.renderAt(T);
    int n = 0, id_mismatch = 0;
    double worst_rel = 0;
    for (int y = 1; y < f.depth.rows; y += 9)
      for (int x = 2; x < f.depth.cols; x += 9) {
        const Vec3 ray_cam = calib.unprojectDistorted(Vec2(x, y));
        const Vec3 dir = T.rotation() * ray_cam.normalized();
        const auto hit = s.scene().intersect(T.translation(), dir);
        ASSERT_TRUE(hit.has_value()) << "room is closed: every ray hits something";
        const double z = hit->t * ray_cam.normalized().z();
        const float d = f.depth.at<float>(y, x);
        ++n;
        if (f.quad_id.at<int>(y, x) != hit->quad) {
          ++id_mismatch;  // only on (sub-1e-5 m) ties at shared edges
          continue;
        }
        worst_rel = std::max(worst_rel, std::abs(d - z) / z);
      }
    EXPECT_GT(n, 3000);
    EXPECT_LT(worst_rel, 2e-5);
    EXPECT_LE(id_mismatch, n / 500);
  }
}

TEST(SynthRender, NearestSurfaceWinsWhateverTheOrder) {
  for (bool near_first : {true, false}) {
    Scene scene;
    const int a = flatTexture(scene, 0.2f), b = flatTexture(scene, 0.8f);
    Quad far = wallFacingMinusX(5.0, 10, a);
    Quad near = wallFacingMinusX(2.0, 0.5, b);
    if (near_first) {
      scene.addQuad(near);
      scene.addQuad(far);
    } else {
      scene.addQuad(far);
      scene.addQuad(near);
    }
    scene.setAmbient(1.0);
    scene.finalize();
    SynthCameraOptions co;
    co.distortion.clear();
    const SynthCamera cam(co);
    const Renderer renderer(scene, cam);
    const RenderedFrame f = renderer.render(lookingAlongX(Vec3::Zero(), 0, 0));
    // Centre: the near square (2 m); corner: the far wall (5 m).
    EXPECT_NEAR(f.depth.at<float>(248, 367), 2.0f, 1e-5);
    EXPECT_NEAR(f.irradiance.at<float>(248, 367), 0.8f, 1e-5);
    EXPECT_NEAR(f.depth.at<float>(5, 5), 5.0f, 1e-5);
    EXPECT_NEAR(f.irradiance.at<float>(5, 5), 0.2f, 1e-5);
    // The near square spans +-0.5 m at 2 m: +-fx/4 pixels around the centre.
    const double half_px = co.fx * 0.5 / 2.0;
    EXPECT_NEAR(f.depth.at<float>(248, static_cast<int>(367.215 + half_px - 1.5)), 2.0f, 1e-5);
    EXPECT_NEAR(f.depth.at<float>(248, static_cast<int>(367.215 + half_px + 1.5)), 5.0f, 1e-5);
  }
}

TEST(SynthRender, BackFacesAreInvisible) {
  Scene scene;
  Quad q = wallFacingMinusX(3.0, 5, flatTexture(scene, 0.5f));
  std::swap(q.edge_u, q.edge_v);  // now facing +x, away from the camera
  scene.addQuad(q);
  scene.finalize();
  const SynthCamera cam;
  const Renderer renderer(scene, cam);
  const RenderedFrame f = renderer.render(lookingAlongX(Vec3::Zero(), 0, 0));
  EXPECT_EQ(cv::countNonZero(f.depth), 0);
  EXPECT_EQ(cv::countNonZero(f.image), 0);
}

TEST(SynthRender, FineTextureIsFilteredNotAliased) {
  // A texture of alternating black and white texels (1 mm) seen from 6 m: a pixel covers ~13
  // texels, so a filtered render is a flat 0.5; point sampling would give black and white noise.
  cv::Mat checker(512, 512, CV_32F);
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x) checker.at<float>(y, x) = ((x + y) % 2) ? 1.f : 0.f;
  Scene scene;
  const int tex = scene.addTexture(Texture::fromImage(checker, 512));
  Quad q = wallFacingMinusX(6.0, 20, tex);
  q.du = Eigen::Vector2d(40000, 0);  // 40 m / 1 mm
  q.dv = Eigen::Vector2d(0, 40000);
  scene.addQuad(q);
  scene.setAmbient(1.0);
  scene.finalize();
  const SynthCamera cam;
  const Renderer renderer(scene, cam);
  const RenderedFrame f = renderer.render(lookingAlongX(Vec3::Zero(), 0.3, 0.1));
  cv::Scalar mean, sd;
  cv::meanStdDev(f.irradiance, mean, sd);
  EXPECT_NEAR(mean[0], 0.5, 0.01);
  EXPECT_LT(sd[0], 0.02);
}

TEST(SynthRender, EdgeAntialiasingBlendsSilhouettes) {
  Scene scene;
  const int a = flatTexture(scene, 0.0f), b = flatTexture(scene, 1.0f);
  scene.addQuad(wallFacingMinusX(5.0, 10, a));
  Quad near = wallFacingMinusX(2.0, 0.5, b);
  near.origin += Vec3(0, 0.0013, 0.0021);  // edges off the pixel grid
  scene.addQuad(near);
  scene.setAmbient(1.0);
  scene.finalize();
  const SynthCamera cam;
  const Renderer renderer(scene, cam);
  const SE3 T = lookingAlongX(Vec3::Zero(), 0.05, 0.03);
  cv::Mat aa, plain;
  renderer.renderIrradiance(T, aa, nullptr, nullptr, true);
  renderer.renderIrradiance(T, plain, nullptr, nullptr, false);
  int mixed_aa = 0, mixed_plain = 0;
  for (int y = 0; y < aa.rows; ++y)
    for (int x = 0; x < aa.cols; ++x) {
      const float v = aa.at<float>(y, x), p = plain.at<float>(y, x);
      if (v > 0.05f && v < 0.95f) ++mixed_aa;
      if (p > 0.05f && p < 0.95f) ++mixed_plain;
    }
  EXPECT_EQ(mixed_plain, 0);
  EXPECT_GT(mixed_aa, 300);  // the square's outline (~4 x 230 px) is partly covered
  // Total light is preserved: the anti-aliased sum equals the point-sampled one to ~ 1 px per edge.
  EXPECT_NEAR(cv::sum(aa)[0], cv::sum(plain)[0], 4 * 230 * 0.5);
}
