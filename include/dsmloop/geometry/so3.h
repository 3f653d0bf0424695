#pragma once
// Rotation helpers on Eigen: hat/vee and the SO(3) exponential and logarithm on unit quaternions.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace dsmloop {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

/// Skew-symmetric matrix of w: hat(w) * v == w.cross(v).
inline Mat3 hat(const Vec3& w) {
  Mat3 m;
  m << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  return m;
}

/// Inverse of hat for a skew-symmetric matrix.
inline Vec3 vee(const Mat3& m) { return Vec3(m(2, 1), m(0, 2), m(1, 0)); }

/// Unit quaternion of the rotation vector w (axis * angle).
inline Quat so3Exp(const Vec3& w) {
  const double theta_sq = w.squaredNorm();
  const double theta = std::sqrt(theta_sq);
  double imag_factor, real_factor;
  if (theta < 1e-8) {
    imag_factor = 0.5 - theta_sq / 48.0;
    real_factor = 1.0 - theta_sq / 8.0;
  } else {
    imag_factor = std::sin(0.5 * theta) / theta;
    real_factor = std::cos(0.5 * theta);
  }
  Quat q(real_factor, imag_factor * w.x(), imag_factor * w.y(), imag_factor * w.z());
  q.normalize();
  return q;
}

/// Rotation vector of a unit quaternion, angle in [0, pi].
inline Vec3 so3Log(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Vec3 v = q.vec();
  const double n = v.norm();
  if (n < 1e-8) {
    // theta ~ 2 n, atan-series: w ~ 2/w * v
    return (2.0 / q.w()) * v;
  }
  const double theta = 2.0 * std::atan2(n, q.w());
  return (theta / n) * v;
}

/// Left Jacobian of SO(3) (the "V" matrix of SE(3)): exp([rho, w]) has translation V(w) * rho.
inline Mat3 so3LeftJacobian(const Vec3& w) {
  const double theta_sq = w.squaredNorm();
  const Mat3 W = hat(w);
  if (theta_sq < 1e-12) return Mat3::Identity() + 0.5 * W + (1.0 / 6.0) * W * W;
  const double theta = std::sqrt(theta_sq);
  return Mat3::Identity() + ((1.0 - std::cos(theta)) / theta_sq) * W +
         ((theta - std::sin(theta)) / (theta_sq * theta)) * W * W;
}

}  // namespace dsmloop
