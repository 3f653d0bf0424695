// Image content (enough structure for gradient and corner based point selection) and the
// optional realism: auto-exposure, vignetting, response, noise, motion blur.
#include <gtest/gtest.h>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;

namespace {
struct Structure {
  int fast = 0;
  double strong = 0, weak = 0;  // fractions of pixels with large / tiny gradients
};
Structure structureOf(const cv::Mat& img) {
  Structure s;
  std::vector<cv::KeyPoint> kps;
  cv::FAST(img, kps, 20, true);
  s.fast = static_cast<int>(kps.size());
  cv::Mat gx, gy, mag;
  cv::Sobel(img, gx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(img, gy, CV_32F, 0, 1, 3, 1.0 / 8);
  cv::magnitude(gx, gy, mag);
  s.strong = cv::countNonZero(mag > 6.0f) / static_cast<double>(img.total());
  s.weak = cv::countNonZero(mag < 1.0f) / static_cast<double>(img.total());
  return s;
}
}  // namespace

TEST(SynthImages, HaveCornersGradientsAndWeakRegions) {
  for (const char* scene : {"room", "corridor", "aliasing"}) {
    SynthOptions o;  // full-size textures, as the program renders them
    o.scene.name = scene;
    o.trajectory.name = std::string(scene) == "room" ? "excursion" : "corridor_laps";
    o.frames = 200;
    const Synthesizer s(o);
    for (size_t k : {size_t{0}, size_t{77}, size_t{160}}) {
      const Structure st = structureOf(s.renderFrame(k).image);
      EXPECT_GE(st.fast, 300) << scene << " frame " << k;
      EXPECT_GE(st.strong, 0.05) << scene << " frame " << k;
      EXPECT_GE(st.weak, 0.05) << scene << " frame " << k;
    }
  }
}

TEST(SynthRealism, NoiseHasTheRequestedSigmaAndDependsOnTheSeed) {
  SynthOptions o = synth_test::fastOptions();
  o.realism.exposure = 0.8;  // nothing saturates
  const Synthesizer clean(o);
  o.realism.noise_sigma = 3.0;
  const Synthesizer noisy(o);
  cv::Mat a, b;
  clean.renderFrame(1).image.convertTo(a, CV_32F);
  noisy.renderFrame(1).image.convertTo(b, CV_32F);
  cv::Scalar mean, sd;
  cv::meanStdDev(b - a, mean, sd);
  EXPECT_NEAR(mean[0], 0.0, 0.05);
  EXPECT_NEAR(sd[0], std::sqrt(9.0 + 1.0 / 12), 0.15);  // noise + rounding
  // Another frame gets other noise.
  const RenderedFrame f1 = noisy.renderAt(noisy.pose(1), o.realism, 0.8, 7), f2 = noisy.renderAt(noisy.pose(1), o.realism, 0.8, 8);
  EXPECT_GT(cv::norm(f1.image, f2.image, cv::NORM_L1), 0.0);
}

TEST(SynthRealism, VignettingDarkensTheCornersOnly) {
  SynthOptions o = synth_test::fastOptions();
  const Synthesizer s(o);
  RealismOptions re;
  re.vignetting = 0.4;
  const SE3 T = s.pose(0);
  const cv::Mat plain = s.renderAt(T, RealismOptions{}, 1.0, 0).image, vig = s.renderAt(T, re, 1.0, 0).image;
  const cv::Mat V = s.renderer().vignette(0.4);
  EXPECT_FLOAT_EQ(V.at<float>(248, 367), 1.0f);
  EXPECT_NEAR(V.at<float>(0, 751), 0.6f, 1e-4);  // the farthest corner from the principal point
  const cv::Rect centre(356, 238, 20, 20), corner(0, 0, 40, 40);
  EXPECT_NEAR(cv::mean(vig(centre))[0], cv::mean(plain(centre))[0], 0.5);
  EXPECT_LT(cv::mean(vig(corner))[0], 0.8 * cv::mean(plain(corner))[0]);
}

TEST(SynthRealism, GammaResponseIsApplied) {
  const Synthesizer s(synth_test::fastOptions());
  RealismOptions re;
  re.gamma = 2.0;
  const RenderedFrame f = s.renderAt(s.pose(2), re, 1.0, 0);
  int checked = 0;
  for (int y = 10; y < 470; y += 37)
    for (int x = 10; x < 740; x += 41) {
      const float e = f.irradiance.at<float>(y, x);
      if (e <= 0.f || e >= 1.f) continue;
      EXPECT_NEAR(f.image.at<uint8_t>(y, x), 255.0 * std::sqrt(e), 0.51);
      ++checked;
    }
  EXPECT_GT(checked, 100);
}

TEST(SynthRealism, AutoExposureFollowsTheSceneBrightness) {
  SynthOptions o = synth_test::fastOptions("corridor", "excursion");
  o.frames = 120;
  o.realism.auto_exposure = true;
  const Synthesizer s(o);
  double lo = 1e9, hi = 0;
  for (size_t k = 0; k < s.size(); ++k) {
    lo = std::min(lo, s.exposure(k));
    hi = std::max(hi, s.exposure(k));
  }
  EXPECT_GT(hi / lo, 1.05);  // it changes
  // and keeps the image near the target brightness
  for (size_t k : {size_t{10}, size_t{60}, size_t{110}})
    EXPECT_NEAR(cv::mean(s.renderFrame(k).image)[0] / 255.0, o.realism.ae_target, 0.12);
  o.realism.auto_exposure = false;
  const Synthesizer fixed(o);
  for (size_t k = 0; k < fixed.size(); k += 10) EXPECT_EQ(fixed.exposure(k), 1.0);
}

TEST(SynthRealism, MotionBlurSmoothsTheImage) {
  SynthOptions o = synth_test::fastOptions("room", "figure8");
  o.trajectory.speed = 2.0;
  const Synthesizer sharp(o);
  o.realism.motion_blur_samples = 8;
  o.realism.exposure_time_s = 0.04;
  const Synthesizer blurred(o);
  auto energy = [](const cv::Mat& img) {
    cv::Mat g;
    cv::Laplacian(img, g, CV_32F);
    return cv::norm(g, cv::NORM_L2SQR);
  };
  const RenderedFrame a = sharp.renderFrame(3), b = blurred.renderFrame(3);
  EXPECT_LT(energy(b.image), 0.8 * energy(a.image));
  // same pose, same depth: blur does not move the frame
  EXPECT_EQ(cv::norm(a.depth, b.depth, cv::NORM_INF), 0.0);
}
