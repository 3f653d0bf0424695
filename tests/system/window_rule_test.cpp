// DSO's distance rule for the keyframe that leaves a full window.
#include <gtest/gtest.h>

#include "dsmloop/system/window_rule.h"

namespace dsmloop {
namespace {

std::vector<Vec3> onLine(const std::vector<double>& xs) {
  std::vector<Vec3> c;
  for (double x : xs) c.emplace_back(x, 0, 0);
  return c;
}

TEST(WindowRule, EvenlySpacedDropsTheSecondOldestNotTheOldest) {
  // Centres at 0..5, newest at 6. Scores -sqrt(6 - x) * sum 1/|x - x_j|: x = 1 has the smallest
  // (-6.89; x = 0: -5.59, x = 2: -6.67), so the oldest keyframe stays and keeps the baseline long.
  EXPECT_EQ(keyframeToDrop(onLine({0, 1, 2, 3, 4, 5}), Vec3(6, 0, 0)), 1u);
}

TEST(WindowRule, OneOfTwoCloseKeyframesLeaves) {
  // A keyframe taken while the camera hardly moved (3 and 3.01): one of the pair goes.
  const size_t d = keyframeToDrop(onLine({0, 1.5, 3, 3.01, 4.5}), Vec3(6, 0, 0));
  EXPECT_TRUE(d == 2 || d == 3) << d;
}

TEST(WindowRule, ADistantOldKeyframeIsKept) {
  // The camera turned back: keyframe 0 is far from the others, and is not the one to leave.
  const std::vector<Vec3> c = {Vec3(10, 0, 0), Vec3(0, 0, 0), Vec3(0.5, 0, 0), Vec3(1, 0, 0), Vec3(1.5, 0, 0)};
  EXPECT_NE(keyframeToDrop(c, Vec3(2, 0, 0)), 0u);
}

TEST(WindowRule, SingleCandidate) { EXPECT_EQ(keyframeToDrop({Vec3(1, 2, 3)}, Vec3(0, 0, 0)), 0u); }

}  // namespace
}  // namespace dsmloop
