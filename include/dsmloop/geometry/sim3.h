#pragma once
// Sim(3): similarity x_b = s * R * x_a + t. Tangent vectors are [rho, omega, sigma] with
// s = exp(sigma), as in Sophus. Name instances by frames: S_world_cam.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>

#include "dsmloop/geometry/se3.h"

namespace dsmloop {

using Vec7 = Eigen::Matrix<double, 7, 1>;
using Mat7 = Eigen::Matrix<double, 7, 7>;

namespace detail {
/// W(sigma, omega) = integral_0^1 exp(sigma u) exp(u hat(omega)) du; translation of exp is W * rho.
inline Mat3 sim3W(double sigma, const Vec3& w) {
  const double theta_sq = w.squaredNorm();
  const double theta = std::sqrt(theta_sq);
  const Mat3 Om = hat(w);
  const Mat3 Om2 = Om * Om;
  const double s = std::exp(sigma);
  const bool small_sigma = std::abs(sigma) < 1e-6;
  const double A = small_sigma ? 1.0 + sigma / 2.0 + sigma * sigma / 6.0 : (s - 1.0) / sigma;
  double B, C;
  if (theta < 1e-6) {
    if (small_sigma) {
      B = 0.5 + sigma / 3.0;
      C = 1.0 / 6.0 + sigma / 8.0;
    } else {
      B = (s * (sigma - 1.0) + 1.0) / (sigma * sigma);
      C = (s * (sigma * sigma - 2.0 * sigma + 2.0) - 2.0) / (2.0 * sigma * sigma * sigma);
    }
  } else {
    const double c = theta_sq + sigma * sigma;
    const double S1 = (s * (sigma * std::sin(theta) - theta * std::cos(theta)) + theta) / c;
    const double C1 = (s * (sigma * std::cos(theta) + theta * std::sin(theta)) - sigma) / c;
    B = S1 / theta;
    C = (A - C1) / theta_sq;
  }
  return A * Mat3::Identity() + B * Om + C * Om2;
}
}  // namespace detail

class Sim3 {
 public:
  static constexpr int DoF = 7;
  using Tangent = Vec7;

  Sim3() : q_(Quat::Identity()), t_(Vec3::Zero()), s_(1.0) {}
  Sim3(const Quat& q, const Vec3& t, double s) : q_(q.normalized()), t_(t), s_(s) {}
  explicit Sim3(const SE3& T, double s = 1.0) : q_(T.quat()), t_(T.translation()), s_(s) {}

  static Sim3 identity() { return Sim3(); }

  const Quat& quat() const { return q_; }
  Mat3 rotation() const { return q_.toRotationMatrix(); }
  const Vec3& translation() const { return t_; }
  Vec3& translation() { return t_; }
  double scale() const { return s_; }
  void setScale(double s) { s_ = s; }
  void setQuat(const Quat& q) { q_ = q.normalized(); }
  /// The rigid part (rotation and translation, scale dropped).
  SE3 se3() const { return SE3(q_, t_); }
  Mat4 matrix() const {
    Mat4 T = Mat4::Identity();
    T.block<3, 3>(0, 0) = s_ * rotation();
    T.block<3, 1>(0, 3) = t_;
    return T;
  }

  Sim3 inverse() const {
    const Quat qi = q_.conjugate();
    const double si = 1.0 / s_;
    return Sim3(qi, -(si * (qi * t_)), si);
  }
  Sim3 operator*(const Sim3& o) const { return Sim3(q_ * o.q_, t_ + s_ * (q_ * o.t_), s_ * o.s_); }
  Vec3 operator*(const Vec3& p) const { return s_ * (q_ * p) + t_; }

  static Sim3 exp(const Vec7& xi) {
    const Vec3 rho = xi.head<3>();
    const Vec3 w = xi.segment<3>(3);
    const double sigma = xi[6];
    return Sim3(so3Exp(w), detail::sim3W(sigma, w) * rho, std::exp(sigma));
  }
  Vec7 log() const {
    const Vec3 w = so3Log(q_);
    const double sigma = std::log(s_);
    Vec7 xi;
    xi.head<3>() = detail::sim3W(sigma, w).lu().solve(t_);
    xi.segment<3>(3) = w;
    xi[6] = sigma;
    return xi;
  }
  /// Adjoint: exp(Ad * xi) == (*this) * exp(xi) * inverse().
  Mat7 adjoint() const {
    Mat7 A = Mat7::Zero();
    const Mat3 R = rotation();
    A.block<3, 3>(0, 0) = s_ * R;
    A.block<3, 3>(0, 3) = hat(t_) * R;
    A.block<3, 1>(0, 6) = -t_;
    A.block<3, 3>(3, 3) = R;
    A(6, 6) = 1.0;
    return A;
  }
  static Sim3 interpolate(const Sim3& a, const Sim3& b, double u) {
    return a * Sim3::exp(u * (a.inverse() * b).log());
  }
  bool isFinite() const { return q_.coeffs().allFinite() && t_.allFinite() && std::isfinite(s_); }

 private:
  Quat q_;
  Vec3 t_;
  double s_;
};

}  // namespace dsmloop
