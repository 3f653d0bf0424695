// The aliasing scene repeats itself: views one segment apart, or a quarter turn of the ring
// apart, are (nearly) the same image; in the corridor scene they are not.
#include <gtest/gtest.h>

#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;

namespace {
/// Fraction of pixels whose grey values differ by more than 8 levels.
double differentFraction(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  return cv::countNonZero(d > 8) / static_cast<double>(d.total());
}
}  // namespace

TEST(SynthAliasing, PlacesRepeatExceptForSmallDetails) {
  const Mat3 quarter = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()).toRotationMatrix();
  // In the south corridor (y ~ -4.8), looking along +x and a little towards the inner wall.
  const SE3 a = poseFromYawPitchRoll(Vec3(-2.3, -4.9, 1.4), 0.35, -0.05, 0.0);
  // Looking at the inner wall, one segment further on.
  const SE3 side = poseFromYawPitchRoll(Vec3(-2.3, -4.9, 1.4), 1.1, -0.05, 0.0);
  const SE3 one_segment(side.rotation(), side.translation() + Vec3(2.4, 0, 0));
  const SE3 quarter_turn(quarter * a.rotation(), quarter * a.translation());
  for (const char* scene : {"aliasing", "corridor"}) {
    SynthOptions o = synth_test::fastOptions(scene, "corridor_laps");
    o.scene.use_photos = false;
    const Synthesizer s(o);
    const cv::Mat ia = s.renderAt(a).image;
    const double seg = differentFraction(s.renderAt(side).image, s.renderAt(one_segment).image);
    const double turn = differentFraction(ia, s.renderAt(quarter_turn).image);
    if (std::string(scene) == "aliasing") {
      // The same segment; only the light from the neighbouring corner lamps differs a little.
      EXPECT_LT(seg, 0.1) << "one segment ahead";
      EXPECT_LT(turn, 0.02) << "a quarter turn of the ring";  // only the plates differ
      EXPECT_GT(turn, 0.0) << "the plates make the places different";
    } else {
      EXPECT_GT(seg, 0.3) << "corridor: one segment ahead";
      EXPECT_GT(turn, 0.3) << "corridor: a quarter turn";
    }
  }
}
