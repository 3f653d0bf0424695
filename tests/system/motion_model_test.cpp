// The constant-velocity model stretched over gaps between tracked frames.
#include "dsmloop/system/motion_model.h"

#include <gtest/gtest.h>

using namespace dsmloop;

namespace {
SE3 aMotion() {
  Vec6 xi;
  xi << 0.10, -0.02, 0.30, 0.01, 0.03, -0.02;  // translation part then rotation part of log
  return SE3::exp(xi);
}
double dist(const SE3& a, const SE3& b) { return (a.inverse() * b).log().norm(); }
}  // namespace

TEST(MotionModel, SameGapKeepsTheMotion) {
  const SE3 m = aMotion();
  EXPECT_LT(dist(motionOver(m, 1, 1), m), 1e-12);
  EXPECT_LT(dist(motionOver(m, 3, 3), m), 1e-12);
}

TEST(MotionModel, LongerGapRepeatsTheMotion) {
  const SE3 m = aMotion();
  // Three frames at constant velocity are the one-frame motion applied three times.
  EXPECT_LT(dist(motionOver(m, 1, 3), m * m * m), 1e-9);
  // A motion measured over two frames, per frame: applied twice it gives the two-frame motion.
  const SE3 half = motionOver(m, 2, 1);
  EXPECT_LT(dist(half * half, m), 1e-9);
  // Zero frames: no motion.
  EXPECT_LT(motionOver(m, 1, 0).log().norm(), 1e-12);
}

TEST(MotionModel, InvalidGapsLeaveTheMotionAsItIs) {
  const SE3 m = aMotion();
  EXPECT_LT(dist(motionOver(m, 0, 3), m), 1e-12);   // the last two frames were the same one
  EXPECT_LT(dist(motionOver(m, 1, -1), m), 1e-12);  // not a count of frames
}
