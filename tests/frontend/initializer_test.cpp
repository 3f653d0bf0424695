// Monocular initialisation on rendered frames: a sideways move initialises with the true
// direction of motion; a static camera, a turning one and a blank image do not, and say why.
#include "dsmloop/frontend/initializer.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <set>
#include <string>

#include "odometry_fixture.h"

using namespace dsmloop;

namespace {
constexpr double kDeg = M_PI / 180.0;

cv::Mat renderMoved(const SE3& m) { return odo_test::synth().renderAt(odo_test::basePose() * m).image; }

// Feeds frames moved by step^k (k = 1..n) from the base pose; returns the first ok result, or
// the last one.
InitResult feed(Initializer& init, const SE3& step, int n, int* frames_used) {
  init.reset(renderMoved(SE3()));
  SE3 m;
  InitResult r;
  for (int k = 1; k <= n; ++k) {
    m = m * step;
    r = init.addFrame(renderMoved(m));
    *frames_used = k;
    if (r.ok) break;
  }
  return r;
}
}  // namespace

TEST(Initializer, SidewaysMoveInitialisesWithTheTrueDirection) {
  Initializer init(odo_test::camera(), InitializerOptions());
  const SE3 step = odo_test::motion(0.03, 0.0, 0.01, 0.0, 0.2 * kDeg, 0.0);
  int k = 0;
  const InitResult r = feed(init, step, 12, &k);
  ASSERT_TRUE(r.ok) << toString(r.failure);
  EXPECT_EQ(r.failure, InitFailure::None);
  SE3 m;
  for (int i = 0; i < k; ++i) m = m * step;
  const SE3 T_cur_first_true = m.inverse();
  // Scale is free: the direction of the translation and the rotation are fixed. It initialises
  // on the first pair with enough parallax (a short baseline: a few degrees of direction error,
  // which the first bundle adjustment refines; a wrong pose is tens of degrees off).
  const double cos_dir = r.T_cur_first.translation().normalized().dot(T_cur_first_true.translation().normalized());
  const double rot_err_deg = (r.T_cur_first.inverse() * T_cur_first_true).log().tail<3>().norm() / kDeg;
  std::printf("initialised after %d frames: %d inliers, direction error %.2f deg, rotation error %.3f deg\n", k, r.inliers,
              std::acos(std::min(1.0, cos_dir)) / kDeg, rot_err_deg);
  EXPECT_GT(cos_dir, std::cos(6.0 * kDeg));
  EXPECT_LT(rot_err_deg, 0.3);
  EXPECT_GE(r.inliers, InitializerOptions().min_tracks);
  EXPECT_GT(r.max_depth, r.min_depth);
}

TEST(Initializer, StaticCameraHasNotEnoughParallax) {
  Initializer init(odo_test::camera(), InitializerOptions());
  int k = 0;
  const InitResult r = feed(init, SE3(), 6, &k);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.failure, InitFailure::NotEnoughParallax) << toString(r.failure);
  EXPECT_TRUE(needsTranslation(r.failure));
}

TEST(Initializer, TurningOnTheSpotDoesNotInitialise) {
  Initializer init(odo_test::camera(), InitializerOptions());
  int k = 0;
  // 0.6 degrees a frame about the vertical: tens of pixels of flow, no baseline.
  const InitResult r = feed(init, odo_test::motion(0, 0, 0, 0, 0.6 * kDeg, 0), 10, &k);
  std::printf("pure rotation, %d frames: %s\n", k, toString(r.failure));
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.failure, InitFailure::None);
}

TEST(Initializer, BlankImageHasTooFewCorners) {
  const PinholeCamera cam = odo_test::camera();
  Initializer init(cam, InitializerOptions());
  const cv::Mat blank(cam.height, cam.width, CV_8U, cv::Scalar(128));
  init.reset(blank);
  const InitResult r = init.addFrame(blank);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.failure, InitFailure::TooFewCorners);
  EXPECT_TRUE(needsNewFirstFrame(r.failure));
}

TEST(Initializer, EveryFailureHasItsOwnWords) {
  std::set<std::string> seen;
  for (int f = static_cast<int>(InitFailure::TooFewCorners); f <= static_cast<int>(InitFailure::TooFewFrames); ++f) {
    const std::string s = toString(static_cast<InitFailure>(f));
    EXPECT_FALSE(s.empty()) << f;
    EXPECT_NE(s, "unknown") << f;
    EXPECT_TRUE(seen.insert(s).second) << s;
  }
  EXPECT_STREQ(toString(InitFailure::None), "");
}
