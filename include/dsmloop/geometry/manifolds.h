#pragma once
// Ceres manifolds (Ceres >= 2.1 Manifold API) for SE(3) and Sim(3) parameter blocks.
//
// Parameter block layout (ambient coordinates):
//   SE3:  [qx, qy, qz, qw, tx, ty, tz]        7 doubles, tangent 6  [rho, omega]
//   Sim3: [qx, qy, qz, qw, tx, ty, tz, s]     8 doubles, tangent 7  [rho, omega, sigma]
// The quaternion is stored in Eigen's coefficient order, so Eigen::Map<const Quat>(x) reads it.
// Perturbations are on the right, in the body frame of the transform, matching SE3/Sim3::exp:
//   Plus(x, delta)  = x * exp(delta)
//   Minus(y, x)     = log(x^-1 * y)
// So for a block holding T_world_cam, delta is expressed in the camera frame.
//
// This header is light (only ceres/manifold.h); implementations live in src/geometry.
#include <ceres/manifold.h>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/geometry/sim3.h"

namespace dsmloop {

/// Writes T into a 7-double SE3 parameter block.
void toParams(const SE3& T, double* x);
/// Writes S into an 8-double Sim3 parameter block.
void toParams(const Sim3& S, double* x);
/// Reads a 7-double SE3 parameter block (the quaternion is normalised).
SE3 se3FromParams(const double* x);
/// Reads an 8-double Sim3 parameter block (the quaternion is normalised).
Sim3 sim3FromParams(const double* x);

/// For autodiff cost functors on these blocks (T = double or ceres::Jet): the transform of a point
/// by an SE3 block (7 values) or a Sim3 block (8 values), in the layout above. The quaternion is
/// normalised here, so a block drifting off unit norm still acts as a rotation.
template <typename T>
Eigen::Matrix<T, 3, 1> se3ParamsAct(const T* x, const Eigen::Matrix<T, 3, 1>& p) {
  const Eigen::Quaternion<T> q = Eigen::Quaternion<T>(x[3], x[0], x[1], x[2]).normalized();
  return q * p + Eigen::Matrix<T, 3, 1>(x[4], x[5], x[6]);
}
template <typename T>
Eigen::Matrix<T, 3, 1> sim3ParamsAct(const T* x, const Eigen::Matrix<T, 3, 1>& p) {
  const Eigen::Quaternion<T> q = Eigen::Quaternion<T>(x[3], x[0], x[1], x[2]).normalized();
  return x[7] * (q * p) + Eigen::Matrix<T, 3, 1>(x[4], x[5], x[6]);
}

class SE3Manifold final : public ceres::Manifold {
 public:
  static constexpr int kAmbient = 7;
  static constexpr int kTangent = 6;
  int AmbientSize() const override { return kAmbient; }
  int TangentSize() const override { return kTangent; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  /// 7x6 row-major d Plus(x, delta) / d delta at delta = 0.
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  /// 6x7 row-major d Minus(y, x) / d y at y = x.
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

class Sim3Manifold final : public ceres::Manifold {
 public:
  static constexpr int kAmbient = 8;
  static constexpr int kTangent = 7;
  int AmbientSize() const override { return kAmbient; }
  int TangentSize() const override { return kTangent; }
  /// Fails (returns false) when the scale of x is not positive and finite.
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  /// 8x7 row-major.
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  /// 7x8 row-major.
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

}  // namespace dsmloop
