#include "dsmloop/mapping/covisible_selection.h"

#include <gtest/gtest.h>

namespace dsmloop {
namespace {

std::vector<Vec2> block(double x0, double x1, double y0, double y1, double step = 8) {
  std::vector<Vec2> out;
  for (double y = y0; y < y1; y += step)
    for (double x = x0; x < x1; x += step) out.push_back(Vec2(x, y));
  return out;
}

TEST(CovisibleSelection, DistanceMapIsTheCityBlockDistanceToTheNearestMarkedCell) {
  std::vector<char> m(5 * 4, 0);
  m[1 * 5 + 1] = 1;
  const std::vector<int> d = cellDistanceMap(m, 5, 4);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 5; ++x) EXPECT_EQ(d[static_cast<size_t>(y * 5 + x)], std::abs(x - 1) + std::abs(y - 1)) << x << "," << y;
  const std::vector<int> none = cellDistanceMap(std::vector<char>(6, 0), 3, 2);
  for (int v : none) EXPECT_EQ(v, 5);
}

TEST(CovisibleSelection, TakesTheKeyframesThatSeeTheEmptyRegions) {
  // 640 x 480; the window covers the left half. Candidate 0 sees the left half again (with many
  // more points), 1 a small patch at the right edge, 2 the whole right half, 3 the right half's
  // top quarter. Taken: 2 first (the largest empty area), then nothing that only repeats.
  const std::vector<Vec2> window = block(0, 320, 0, 480);
  std::vector<CovisibleCandidate> c(4);
  c[0].pixels = block(0, 320, 0, 480, 2);
  c[1].pixels = block(600, 640, 0, 40);
  c[2].pixels = block(320, 640, 0, 480);
  c[3].pixels = block(320, 640, 0, 120);
  const std::vector<int> one = selectByDistanceMap(640, 480, window, c, 1);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0], 2);
  // With a budget of 3: after 2 the image is covered; 0, 1 and 3 add nothing and are not taken.
  EXPECT_EQ(selectByDistanceMap(640, 480, window, c, 3), std::vector<int>{2});
  // Without candidate 2: the top quarter (3, index 2 here) is taken; the edge patch (1) lies
  // inside its area and then adds nothing.
  std::vector<CovisibleCandidate> c2 = {c[0], c[1], c[3]};
  EXPECT_EQ(selectByDistanceMap(640, 480, window, c2, 3), std::vector<int>{2});
}

TEST(CovisibleSelection, AnEmptyWindowTakesTheWidestView) {
  std::vector<CovisibleCandidate> c(2);
  c[0].pixels = block(0, 100, 0, 100);
  c[1].pixels = block(0, 640, 0, 480, 32);
  const std::vector<int> t = selectByDistanceMap(640, 480, {}, c, 2);
  ASSERT_FALSE(t.empty());
  EXPECT_EQ(t[0], 1);
}

}  // namespace
}  // namespace dsmloop
