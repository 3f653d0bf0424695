// The SE3 and Sim3 Ceres manifolds: Ceres' own invariant checks (manifold_test_utils.h: x + 0 = x,
// (x + d) - x = d, x + (y - x) = y, Plus/Minus Jacobians against numeric differentiation,
// MinusJacobian * PlusJacobian = I), plus the double cover and a small solve.
#include <ceres/ceres.h>
#include <ceres/manifold_test_utils.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "dsmloop/geometry/manifolds.h"

namespace dsmloop {
namespace {

using namespace ceres;  // NOLINT: EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD names its matchers unqualified

template <int N>
Eigen::Matrix<double, N, 1> randomVec(std::mt19937& rng, double sigma = 1.0) {
  std::normal_distribution<double> n(0.0, sigma);
  Eigen::Matrix<double, N, 1> v;
  for (int k = 0; k < N; ++k) v[k] = n(rng);
  return v;
}

Vector se3Params(const SE3& T) {
  Vector x(7);
  toParams(T, x.data());
  return x;
}
Vector sim3Params(const Sim3& S) {
  Vector x(8);
  toParams(S, x.data());
  return x;
}

TEST(SE3Manifold, CeresInvariants) {
  std::mt19937 rng(21);
  const SE3Manifold m;
  EXPECT_EQ(m.AmbientSize(), 7);
  EXPECT_EQ(m.TangentSize(), 6);
  for (int i = 0; i < 40; ++i) {
    const SE3 X = SE3::exp(randomVec<6>(rng, 1.5));
    const Vector x = se3Params(X);
    const Vector delta = randomVec<6>(rng, 0.5);
    // y near enough to x that q_x^-1 q_y keeps w >= 0 on the same cover sheet
    const Vector y = se3Params(X * SE3::exp(randomVec<6>(rng, 0.5)));
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, 1e-7);
  }
}

TEST(Sim3Manifold, CeresInvariants) {
  std::mt19937 rng(22);
  const Sim3Manifold m;
  EXPECT_EQ(m.AmbientSize(), 8);
  EXPECT_EQ(m.TangentSize(), 7);
  for (int i = 0; i < 40; ++i) {
    const Sim3 X = Sim3::exp(randomVec<7>(rng, 1.0));
    const Vector x = sim3Params(X);
    const Vector delta = randomVec<7>(rng, 0.5);
    const Vector y = sim3Params(X * Sim3::exp(randomVec<7>(rng, 0.5)));
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, 1e-7);
  }
}

TEST(Manifolds, PlusIsRightMultiplicationByExp) {
  std::mt19937 rng(23);
  const SE3 X = SE3::exp(randomVec<6>(rng));
  const Vec6 d = randomVec<6>(rng, 0.3);
  double out[7];
  ASSERT_TRUE(SE3Manifold().Plus(se3Params(X).data(), d.data(), out));
  EXPECT_LT((se3FromParams(out).matrix() - (X * SE3::exp(d)).matrix()).norm(), 1e-12);

  const Sim3 S = Sim3::exp(randomVec<7>(rng));
  const Vec7 e = randomVec<7>(rng, 0.3);
  double out8[8];
  ASSERT_TRUE(Sim3Manifold().Plus(sim3Params(S).data(), e.data(), out8));
  EXPECT_LT((sim3FromParams(out8).matrix() - (S * Sim3::exp(e)).matrix()).norm(), 1e-12);
}

TEST(Manifolds, MinusIgnoresTheQuaternionSign) {
  std::mt19937 rng(24);
  const SE3 X = SE3::exp(randomVec<6>(rng));
  Vector x = se3Params(X), y = x;
  y.head<4>() *= -1.0;  // the same pose
  Vec6 d;
  ASSERT_TRUE(SE3Manifold().Minus(y.data(), x.data(), d.data()));
  EXPECT_LT(d.norm(), 1e-12);
  Vector s = sim3Params(Sim3(X, 2.0)), t = s;
  t.head<4>() *= -1.0;
  Vec7 e;
  ASSERT_TRUE(Sim3Manifold().Minus(t.data(), s.data(), e.data()));
  EXPECT_LT(e.norm(), 1e-12);
}

TEST(Sim3Manifold, RejectsNonPositiveScale) {
  Vector x = sim3Params(Sim3());
  x[7] = 0.0;
  Vec7 d = Vec7::Zero();
  double out[8];
  EXPECT_FALSE(Sim3Manifold().Plus(x.data(), d.data(), out));
  double J[56];
  EXPECT_FALSE(Sim3Manifold().MinusJacobian(x.data(), J));
}

TEST(Manifolds, ParamsActMatchesTheGroups) {
  std::mt19937 rng(26);
  const SE3 T = SE3::exp(randomVec<6>(rng));
  const Sim3 S = Sim3::exp(randomVec<7>(rng));
  const Vec3 p = randomVec<3>(rng);
  Vector x = se3Params(T), y = sim3Params(S);
  EXPECT_LT((se3ParamsAct(x.data(), p) - T * p).norm(), 1e-12);
  EXPECT_LT((sim3ParamsAct(y.data(), p) - S * p).norm(), 1e-12);
  x.head<4>() *= 3.0;  // off unit norm: still the same rotation
  EXPECT_LT((se3ParamsAct(x.data(), p) - T * p).norm(), 1e-12);
}

// Residual b - (s R a + t) on a Sim3 parameter block in dsmloop's layout.
struct PointResidual {
  Vec3 a, b;
  template <typename T>
  bool operator()(const T* x, T* r) const {
    const Eigen::Matrix<T, 3, 1> p = sim3ParamsAct(x, Eigen::Matrix<T, 3, 1>(a.cast<T>()));
    for (int k = 0; k < 3; ++k) r[k] = T(b[k]) - p[k];
    return true;
  }
};

TEST(Sim3Manifold, SolvesAPointAlignmentProblem) {
  std::mt19937 rng(25);
  const Sim3 S_true(so3Exp(Vec3(0.4, -0.9, 1.7)), Vec3(1, -2, 0.5), 2.5);
  ceres::Problem problem;
  Vector x = sim3Params(Sim3());
  for (int i = 0; i < 30; ++i) {
    const Vec3 a = randomVec<3>(rng);
    auto* cost = new ceres::AutoDiffCostFunction<PointResidual, 3, 8>(new PointResidual{a, S_true * a});
    problem.AddResidualBlock(cost, nullptr, x.data());
  }
  problem.SetManifold(x.data(), new Sim3Manifold);
  ceres::Solver::Options opts;
  opts.max_num_iterations = 100;
  opts.function_tolerance = 1e-16;
  opts.gradient_tolerance = 1e-16;
  opts.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, &problem, &summary);
  const Sim3 S = sim3FromParams(x.data());
  EXPECT_LT((S.matrix() - S_true.matrix()).norm(), 1e-8) << summary.BriefReport();
  EXPECT_NEAR(S.scale(), 2.5, 1e-9);
}

}  // namespace
}  // namespace dsmloop
