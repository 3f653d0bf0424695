#include "dsmloop/geometry/manifolds.h"

#include <cmath>

namespace dsmloop {

namespace {
Quat quatFromParams(const double* x) { return Quat(x[3], x[0], x[1], x[2]).normalized(); }

/// d(q * exp(omega)) / d omega at omega = 0, as 4x3 (rows qx qy qz qw).
Eigen::Matrix<double, 4, 3> quatPlusJacobian(const Quat& q) {
  Eigen::Matrix<double, 4, 3> J;
  J.topRows<3>() = 0.5 * (q.w() * Mat3::Identity() + hat(q.vec()));
  J.row(3) = -0.5 * q.vec().transpose();
  return J;
}

/// d log(q^-1 * p) / d p at p = q, as 3x4 (columns qx qy qz qw).
Eigen::Matrix<double, 3, 4> quatMinusJacobian(const Quat& q) {
  Eigen::Matrix<double, 3, 4> J;
  J.leftCols<3>() = 2.0 * (q.w() * Mat3::Identity() - hat(q.vec()));
  J.col(3) = -2.0 * q.vec();
  return J;
}
}  // namespace

void toParams(const SE3& T, double* x) {
  const Quat& q = T.quat();
  x[0] = q.x(); x[1] = q.y(); x[2] = q.z(); x[3] = q.w();
  x[4] = T.translation().x(); x[5] = T.translation().y(); x[6] = T.translation().z();
}

void toParams(const Sim3& S, double* x) {
  const Quat& q = S.quat();
  x[0] = q.x(); x[1] = q.y(); x[2] = q.z(); x[3] = q.w();
  x[4] = S.translation().x(); x[5] = S.translation().y(); x[6] = S.translation().z();
  x[7] = S.scale();
}

SE3 se3FromParams(const double* x) { return SE3(quatFromParams(x), Vec3(x[4], x[5], x[6])); }

Sim3 sim3FromParams(const double* x) { return Sim3(quatFromParams(x), Vec3(x[4], x[5], x[6]), x[7]); }

// ---------------------------------------------------------------- SE3

bool SE3Manifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  const Vec6 d = Eigen::Map<const Vec6>(delta);
  const SE3 r = se3FromParams(x) * SE3::exp(d);
  if (!r.isFinite()) return false;
  toParams(r, x_plus_delta);
  return true;
}

bool SE3Manifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  const Quat q = quatFromParams(x);
  J.block<4, 3>(0, 3) = quatPlusJacobian(q);
  J.block<3, 3>(4, 0) = q.toRotationMatrix();
  return true;
}

bool SE3Manifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  const Vec6 d = (se3FromParams(x).inverse() * se3FromParams(y)).log();
  if (!d.allFinite()) return false;
  Eigen::Map<Vec6> out(y_minus_x);
  out = d;
  return true;
}

bool SE3Manifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  const Quat q = quatFromParams(x);
  J.block<3, 3>(0, 4) = q.toRotationMatrix().transpose();
  J.block<3, 4>(3, 0) = quatMinusJacobian(q);
  return true;
}

// ---------------------------------------------------------------- Sim3

bool Sim3Manifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  if (!(x[7] > 0.0) || !std::isfinite(x[7])) return false;
  const Vec7 d = Eigen::Map<const Vec7>(delta);
  const Sim3 r = sim3FromParams(x) * Sim3::exp(d);
  if (!r.isFinite() || !(r.scale() > 0.0)) return false;
  toParams(r, x_plus_delta);
  return true;
}

bool Sim3Manifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 8, 7, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  const Quat q = quatFromParams(x);
  J.block<4, 3>(0, 3) = quatPlusJacobian(q);
  J.block<3, 3>(4, 0) = x[7] * q.toRotationMatrix();
  J(7, 6) = x[7];
  return true;
}

bool Sim3Manifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  if (!(x[7] > 0.0) || !(y[7] > 0.0)) return false;
  const Vec7 d = (sim3FromParams(x).inverse() * sim3FromParams(y)).log();
  if (!d.allFinite()) return false;
  Eigen::Map<Vec7> out(y_minus_x);
  out = d;
  return true;
}

bool Sim3Manifold::MinusJacobian(const double* x, double* jacobian) const {
  if (!(x[7] > 0.0)) return false;
  Eigen::Map<Eigen::Matrix<double, 7, 8, Eigen::RowMajor>> J(jacobian);
  J.setZero();
  const Quat q = quatFromParams(x);
  J.block<3, 3>(0, 4) = q.toRotationMatrix().transpose() / x[7];
  J.block<3, 4>(3, 0) = quatMinusJacobian(q);
  J(6, 7) = 1.0 / x[7];
  return true;
}

}  // namespace dsmloop
