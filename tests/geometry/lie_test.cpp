// SO(3), SE(3) and Sim(3): exp/log round trips, Jacobians against numeric differences, adjoints,
// group axioms, and the awkward angles (near 0 and near pi).
#include <gtest/gtest.h>

#include <random>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/geometry/sim3.h"
#include "dsmloop/geometry/so3.h"

namespace dsmloop {
namespace {

template <int N>
Eigen::Matrix<double, N, 1> randomVec(std::mt19937& rng, double sigma = 1.0) {
  std::normal_distribution<double> n(0.0, sigma);
  Eigen::Matrix<double, N, 1> v;
  for (int k = 0; k < N; ++k) v[k] = n(rng);
  return v;
}

Vec3 clampAngle(Vec3 w, double max_angle) {
  if (w.norm() > max_angle) w *= max_angle / w.norm();
  return w;
}

Mat3 rodrigues(const Vec3& w) {
  const double th = w.norm();
  if (th == 0.0) return Mat3::Identity();
  return Eigen::AngleAxisd(th, w / th).toRotationMatrix();
}

TEST(SO3, HatVee) {
  std::mt19937 rng(1);
  for (int i = 0; i < 20; ++i) {
    const Vec3 a = randomVec<3>(rng), b = randomVec<3>(rng);
    EXPECT_LT((hat(a) * b - a.cross(b)).norm(), 1e-14);
    EXPECT_EQ(vee(hat(a)), a);
    EXPECT_LT((hat(a) + hat(a).transpose()).norm(), 1e-16);
  }
}

TEST(SO3, ExpMatchesRodriguesAndLogInverts) {
  std::mt19937 rng(2);
  for (int i = 0; i < 300; ++i) {
    const Vec3 w = clampAngle(randomVec<3>(rng, 1.5), 3.1);
    EXPECT_LT((so3Exp(w).toRotationMatrix() - rodrigues(w)).norm(), 1e-12);
    EXPECT_LT((so3Log(so3Exp(w)) - w).norm(), 1e-10) << w.transpose();
  }
}

TEST(SO3, SmallAndLargeAngles) {
  for (double th : {0.0, 1e-12, 1e-9, 1e-7, 1e-4}) {
    const Vec3 w = th * Vec3(0.3, -0.5, 0.8).normalized();
    EXPECT_LT((so3Log(so3Exp(w)) - w).norm(), 1e-15 + 1e-10 * th) << th;
    EXPECT_LT((so3Exp(w).toRotationMatrix() - rodrigues(w)).norm(), 1e-14) << th;
  }
  // near pi the axis must survive (the sign of the quaternion is normalised to w >= 0)
  for (double th : {M_PI - 1e-3, M_PI - 1e-7, M_PI}) {
    const Vec3 axis = Vec3(1, 2, -2).normalized();
    const Quat q = so3Exp(th * axis);
    const Vec3 back = so3Log(q);
    EXPECT_NEAR(back.norm(), th, 1e-9);
    EXPECT_LT((rodrigues(back) - rodrigues(th * axis)).norm(), 1e-9);
    // q and -q are the same rotation: the logarithm must be too
    Quat nq = q;
    nq.coeffs() *= -1.0;
    EXPECT_LT((rodrigues(so3Log(nq)) - rodrigues(th * axis)).norm(), 1e-9);
  }
  // angles above pi wrap to the equivalent rotation of angle 2 pi - theta
  const Vec3 w = 4.0 * Vec3::UnitZ();
  EXPECT_NEAR(so3Log(so3Exp(w)).norm(), 2.0 * M_PI - 4.0, 1e-12);
}

TEST(SO3, LeftJacobianIsTheDerivativeOfExp) {
  // exp(w + d) ~ exp(J_l(w) d) exp(w)
  std::mt19937 rng(3);
  for (int i = 0; i < 50; ++i) {
    const Vec3 w = clampAngle(randomVec<3>(rng), 3.0);
    const Mat3 J = so3LeftJacobian(w);
    Mat3 Jn;
    const double h = 1e-6;
    for (int k = 0; k < 3; ++k) {
      const Vec3 d = h * Vec3::Unit(k);
      const Vec3 plus = so3Log(so3Exp(w + d) * so3Exp(w).conjugate());
      const Vec3 minus = so3Log(so3Exp(w - d) * so3Exp(w).conjugate());
      Jn.col(k) = (plus - minus) / (2 * h);
    }
    EXPECT_LT((J - Jn).norm(), 1e-7) << w.transpose();
  }
  EXPECT_LT((so3LeftJacobian(Vec3(1e-9, 0, 0)) - Mat3::Identity()).norm(), 1e-9);
}

TEST(SE3, ExpLogRoundTripAndMatrix) {
  std::mt19937 rng(4);
  for (int i = 0; i < 200; ++i) {
    Vec6 xi = randomVec<6>(rng);
    xi.tail<3>() = clampAngle(xi.tail<3>(), 3.0);
    const SE3 T = SE3::exp(xi);
    EXPECT_LT((T.log() - xi).norm(), 1e-9);
    // matrix exponential of the twist, by series, as an independent check
    Mat4 X = Mat4::Zero();
    X.block<3, 3>(0, 0) = hat(xi.tail<3>());
    X.block<3, 1>(0, 3) = xi.head<3>();
    Mat4 E = Mat4::Identity(), term = Mat4::Identity();
    for (int k = 1; k < 40; ++k) {
      term = term * X / k;
      E += term;
    }
    EXPECT_LT((T.matrix() - E).norm(), 1e-9);
  }
}

TEST(SE3, GroupAxiomsAndAction) {
  std::mt19937 rng(5);
  for (int i = 0; i < 50; ++i) {
    const SE3 A = SE3::exp(randomVec<6>(rng)), B = SE3::exp(randomVec<6>(rng)), C = SE3::exp(randomVec<6>(rng));
    const Vec3 p = randomVec<3>(rng);
    EXPECT_LT((((A * B) * C).matrix() - (A * (B * C)).matrix()).norm(), 1e-11);
    EXPECT_LT(((A * A.inverse()).matrix() - Mat4::Identity()).norm(), 1e-12);
    EXPECT_LT(((A * B) * p - A * (B * p)).norm(), 1e-12);
    EXPECT_LT((A * p - (A.matrix() * p.homogeneous()).head<3>()).norm(), 1e-12);
    EXPECT_LT((SE3(A.matrix()).matrix() - A.matrix()).norm(), 1e-12);
    EXPECT_LT((A.cast_act<double>(p) - A * p).norm(), 1e-15);
  }
}

TEST(SE3, AdjointIdentity) {
  std::mt19937 rng(6);
  for (int i = 0; i < 50; ++i) {
    const SE3 T = SE3::exp(randomVec<6>(rng));
    const Vec6 xi = randomVec<6>(rng, 0.5);
    const Mat4 lhs = SE3::exp(T.adjoint() * xi).matrix();
    const Mat4 rhs = (T * SE3::exp(xi) * T.inverse()).matrix();
    EXPECT_LT((lhs - rhs).norm(), 1e-9);
  }
}

TEST(SE3, InterpolateEndsAndMidpoint) {
  std::mt19937 rng(7);
  const SE3 a = SE3::exp(randomVec<6>(rng)), b = SE3::exp(randomVec<6>(rng));
  EXPECT_LT((SE3::interpolate(a, b, 0.0).matrix() - a.matrix()).norm(), 1e-12);
  EXPECT_LT((SE3::interpolate(a, b, 1.0).matrix() - b.matrix()).norm(), 1e-9);
  const SE3 m = SE3::interpolate(a, b, 0.5);
  // the midpoint is half way along the geodesic from both ends
  EXPECT_LT(((a.inverse() * m).log() - (m.inverse() * b).log()).norm(), 1e-9);
}

TEST(Sim3, WMatchesNumericIntegral) {
  // W(sigma, w) = int_0^1 exp(sigma u) exp(u hat(w)) du, by Simpson's rule
  std::mt19937 rng(8);
  for (int i = 0; i < 30; ++i) {
    const Vec3 w = clampAngle(randomVec<3>(rng), 3.0) * (i % 5 == 0 ? 1e-8 : 1.0);
    const double sigma = (i % 3 == 0 ? 1e-8 : 1.0) * randomVec<1>(rng)[0];
    const int n = 2000;
    Mat3 S = Mat3::Zero();
    for (int k = 0; k <= n; ++k) {
      const double u = static_cast<double>(k) / n;
      const double c = (k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2);
      S += c * std::exp(sigma * u) * rodrigues(u * w);
    }
    S /= 3.0 * n;
    EXPECT_LT((detail::sim3W(sigma, w) - S).norm(), 1e-9) << "sigma " << sigma << " w " << w.transpose();
  }
}

TEST(Sim3, ExpLogRoundTripAxiomsAndAdjoint) {
  std::mt19937 rng(9);
  for (int i = 0; i < 200; ++i) {
    Vec7 xi = randomVec<7>(rng);
    xi.segment<3>(3) = clampAngle(xi.segment<3>(3), 3.0);
    if (i % 10 == 0) xi[6] = 0.0;           // pure SE(3)
    if (i % 10 == 1) xi.segment<3>(3).setZero();  // no rotation
    const Sim3 S = Sim3::exp(xi);
    EXPECT_LT((S.log() - xi).norm(), 1e-9) << xi.transpose();
    EXPECT_NEAR(S.scale(), std::exp(xi[6]), 1e-12 * S.scale());
  }
  for (int i = 0; i < 50; ++i) {
    const Sim3 A = Sim3::exp(randomVec<7>(rng)), B = Sim3::exp(randomVec<7>(rng));
    const Vec3 p = randomVec<3>(rng);
    EXPECT_LT(((A * B) * p - A * (B * p)).norm(), 1e-10 * (1 + p.norm()));
    EXPECT_LT(((A * A.inverse()).matrix() - Mat4::Identity()).norm(), 1e-10);
    EXPECT_LT((A * p - (A.matrix() * p.homogeneous()).head<3>()).norm(), 1e-10);
    const Vec7 xi = randomVec<7>(rng, 0.3);
    const Mat4 lhs = Sim3::exp(A.adjoint() * xi).matrix();
    const Mat4 rhs = (A * Sim3::exp(xi) * A.inverse()).matrix();
    EXPECT_LT((lhs - rhs).norm(), 1e-8 * (1 + rhs.norm()));
  }
  // with sigma = 0 Sim3::exp agrees with SE3::exp
  const Vec6 t6 = randomVec<6>(rng);
  Vec7 t7;
  t7 << t6, 0.0;
  EXPECT_LT((Sim3::exp(t7).matrix() - SE3::exp(t6).matrix()).norm(), 1e-12);
}

}  // namespace
}  // namespace dsmloop
