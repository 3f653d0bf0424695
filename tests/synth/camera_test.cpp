// The synthetic camera: distortion inverse, ray table, agreement with io's camera model.
#include <gtest/gtest.h>

#include <random>

#include "dsmloop/io/camera.h"
#include "dsmloop/synth/camera.h"
#include "dsmloop/util/error.h"

using namespace dsmloop;
using namespace dsmloop::synth;

TEST(SynthCamera, RayTableProjectsBackToPixelCentres) {
  const SynthCamera cam;
  double worst = 0;
  for (int y = 0; y < cam.height(); y += 7)
    for (int x = 0; x < cam.width(); x += 7) {
      const float* r = cam.ray(x, y);
      EXPECT_NEAR(std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]), 1.0, 1e-6);
      const Vec2 uv = cam.projectDistorted(Vec3(r[0], r[1], r[2]));
      worst = std::max(worst, (uv - Vec2(x, y)).norm());
    }
  EXPECT_LT(worst, 2e-3);  // float storage of the rays
  // corners too (strongest distortion)
  for (const Vec2 c : {Vec2(0, 0), Vec2(751, 0), Vec2(0, 479), Vec2(751, 479)}) {
    const float* r = cam.ray(static_cast<int>(c.x()), static_cast<int>(c.y()));
    EXPECT_LT((cam.projectDistorted(Vec3(r[0], r[1], r[2])) - c).norm(), 2e-3);
  }
}

TEST(SynthCamera, UnprojectInvertsProject) {
  const SynthCamera cam;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ux(-5, 756), uy(-5, 484);
  for (int i = 0; i < 500; ++i) {
    const Vec2 uv(ux(rng), uy(rng));
    const Vec3 ray = cam.unprojectDistorted(uv);
    EXPECT_NEAR((cam.projectDistorted(ray * 2.5) - uv).norm(), 0.0, 1e-7);
  }
}

TEST(SynthCamera, AgreesWithIoCameraModel) {
  const SynthCamera cam;
  const CameraCalibration calib = cam.calibration();
  EXPECT_EQ(calib.model, DistortionModel::RadTan);
  EXPECT_EQ(calib.width, 752);
  EXPECT_DOUBLE_EQ(calib.fx, 458.654);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  for (int i = 0; i < 200; ++i) {
    const Vec3 p(u(rng), u(rng) * 0.6, 1.0);
    EXPECT_LT((cam.projectDistorted(p) - calib.projectDistorted(p)).norm(), 1e-9);
  }
}

TEST(SynthCamera, PinholeHasNoDistortion) {
  SynthCameraOptions o;
  o.distortion.clear();
  const SynthCamera cam(o);
  const Vec3 p(0.3, -0.2, 1.7);
  const Vec2 uv = cam.projectDistorted(p);
  EXPECT_NEAR(uv.x(), o.fx * p.x() / p.z() + o.cx, 1e-12);
  EXPECT_NEAR(uv.y(), o.fy * p.y() / p.z() + o.cy, 1e-12);
  EXPECT_EQ(cam.calibration().model, DistortionModel::None);
}

TEST(SynthCamera, RejectsBadOptions) {
  SynthCameraOptions o;
  o.fx = -1;
  EXPECT_THROW(o.check(), InputError);
  o = SynthCameraOptions();
  o.distortion = {0.1, 0.2, 0.3};
  EXPECT_THROW(o.check(), InputError);
  o = SynthCameraOptions();
  o.rate_hz = 0;
  EXPECT_THROW(o.check(), InputError);
  // A distortion that folds over inside the image cannot be rendered exactly.
  o = SynthCameraOptions();
  o.distortion = {-3.0, 0.0, 0.0, 0.0};
  EXPECT_THROW(SynthCamera{o}, InputError);
}
