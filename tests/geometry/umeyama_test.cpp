#include <gtest/gtest.h>

#include <random>

#include "dsmloop/geometry/umeyama.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

std::vector<Vec3> randomPoints(std::mt19937& rng, size_t n) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<Vec3> p(n);
  for (Vec3& v : p) v = Vec3(g(rng), g(rng), g(rng));
  return p;
}

TEST(Umeyama, RecoversAnExactSimilarityAndRigidTransform) {
  std::mt19937 rng(31);
  for (int i = 0; i < 20; ++i) {
    const Sim3 S(so3Exp(Vec3(0.5 * i, -0.3, 0.1 * i)), Vec3(i, 2, -1), 0.2 + 0.3 * i);
    const std::vector<Vec3> a = randomPoints(rng, 10 + i);
    std::vector<Vec3> b;
    for (const Vec3& p : a) b.push_back(S * p);
    const UmeyamaResult r = umeyamaAlignment(a, b, true);
    EXPECT_LT((r.S_b_a.matrix() - S.matrix()).norm(), 1e-9 * (1 + S.scale()));
    EXPECT_LT(r.rmse, 1e-9);
    EXPECT_FALSE(r.degenerate);
    // rigid: with scale 1 data, with_scale = false recovers it too and reports scale 1
    std::vector<Vec3> c;
    const SE3 T = S.se3();
    for (const Vec3& p : a) c.push_back(T * p);
    const UmeyamaResult rr = umeyamaAlignment(a, c, false);
    EXPECT_EQ(rr.S_b_a.scale(), 1.0);
    EXPECT_LT((rr.S_b_a.matrix() - Sim3(T).matrix()).norm(), 1e-9);
  }
}

TEST(Umeyama, IsTheLeastSquaresOptimumUnderNoise) {
  std::mt19937 rng(32);
  std::normal_distribution<double> noise(0.0, 0.05);
  const Sim3 S(so3Exp(Vec3(1, 2, 3)), Vec3(0.1, 0.2, 0.3), 1.7);
  const std::vector<Vec3> a = randomPoints(rng, 200);
  std::vector<Vec3> b;
  for (const Vec3& p : a) b.push_back(S * p + Vec3(noise(rng), noise(rng), noise(rng)));
  const UmeyamaResult r = umeyamaAlignment(a, b, true);
  EXPECT_NEAR(r.S_b_a.scale(), 1.7, 0.02);
  const auto cost = [&](const Sim3& X) {
    double c = 0;
    for (size_t i = 0; i < a.size(); ++i) c += (b[i] - X * a[i]).squaredNorm();
    return c;
  };
  const double best = cost(r.S_b_a);
  EXPECT_NEAR(std::sqrt(best / a.size()), r.rmse, 1e-12);
  // any small perturbation of the estimate increases the cost
  std::normal_distribution<double> g(0.0, 1e-3);
  for (int k = 0; k < 50; ++k) {
    Vec7 d;
    for (int j = 0; j < 7; ++j) d[j] = g(rng);
    EXPECT_GT(cost(r.S_b_a * Sim3::exp(d)), best);
  }
}

TEST(Umeyama, NeverReturnsAReflection) {
  std::mt19937 rng(33);
  const std::vector<Vec3> a = randomPoints(rng, 30);
  std::vector<Vec3> b;
  for (const Vec3& p : a) b.push_back(Vec3(p.x(), p.y(), -p.z()));  // a mirror image
  const UmeyamaResult r = umeyamaAlignment(a, b, true);
  EXPECT_NEAR(r.S_b_a.rotation().determinant(), 1.0, 1e-12);
  EXPECT_GT(r.rmse, 0.1);
}

TEST(Umeyama, DegenerateAndBadInput) {
  std::vector<Vec3> line, line2;
  for (int i = 0; i < 5; ++i) {
    line.push_back(Vec3(i, 0, 0));
    line2.push_back(Vec3(0, 2.0 * i, 0));
  }
  const UmeyamaResult r = umeyamaAlignment(line, line2, true);
  EXPECT_TRUE(r.degenerate);  // the rotation about the line is not determined
  EXPECT_NEAR(r.S_b_a.scale(), 2.0, 1e-12);
  EXPECT_LT(r.rmse, 1e-12);   // but the points still fit
  const std::vector<Vec3> same(4, Vec3(1, 2, 3));
  EXPECT_THROW(umeyamaAlignment(same, line2.size() == 5 ? std::vector<Vec3>(4, Vec3(0, 0, 0)) : same, true),
               InputError);
  EXPECT_NO_THROW(umeyamaAlignment(same, std::vector<Vec3>(4, Vec3(0, 0, 0)), false));
  EXPECT_THROW(umeyamaAlignment({}, {}, false), std::invalid_argument);
  EXPECT_THROW(umeyamaAlignment(line, same, false), std::invalid_argument);
}

}  // namespace
}  // namespace dsmloop
