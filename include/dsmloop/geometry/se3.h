#pragma once
// SE(3): rigid transform x_b = R * x_a + t, stored as unit quaternion + translation.
// Name instances by frames: T_world_cam maps points in the camera frame to the world frame.
// Tangent vectors are [rho (translation part), omega (rotation part)], as in Sophus.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

#include "dsmloop/geometry/so3.h"

namespace dsmloop {

using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat4 = Eigen::Matrix4d;

class SE3 {
 public:
  static constexpr int DoF = 6;
  using Tangent = Vec6;

  SE3() : q_(Quat::Identity()), t_(Vec3::Zero()) {}
  SE3(const Quat& q, const Vec3& t) : q_(q.normalized()), t_(t) {}
  SE3(const Mat3& R, const Vec3& t) : q_(Quat(R).normalized()), t_(t) {}
  explicit SE3(const Mat4& T) : q_(Quat(Mat3(T.block<3, 3>(0, 0))).normalized()), t_(T.block<3, 1>(0, 3)) {}

  static SE3 identity() { return SE3(); }

  const Quat& quat() const { return q_; }
  const Vec3& translation() const { return t_; }
  Vec3& translation() { return t_; }
  Mat3 rotation() const { return q_.toRotationMatrix(); }
  void setQuat(const Quat& q) { q_ = q.normalized(); }
  Mat4 matrix() const {
    Mat4 T = Mat4::Identity();
    T.block<3, 3>(0, 0) = rotation();
    T.block<3, 1>(0, 3) = t_;
    return T;
  }
  Eigen::Matrix<double, 3, 4> matrix3x4() const { return matrix().topRows<3>(); }

  SE3 inverse() const {
    const Quat qi = q_.conjugate();
    return SE3(qi, -(qi * t_));
  }
  SE3 operator*(const SE3& o) const { return SE3(q_ * o.q_, t_ + q_ * o.t_); }
  Vec3 operator*(const Vec3& p) const { return q_ * p + t_; }

  static SE3 exp(const Vec6& xi) {
    const Vec3 rho = xi.head<3>();
    const Vec3 w = xi.tail<3>();
    return SE3(so3Exp(w), so3LeftJacobian(w) * rho);
  }
  Vec6 log() const {
    const Vec3 w = so3Log(q_);
    Vec6 xi;
    xi.head<3>() = so3LeftJacobian(w).inverse() * t_;
    xi.tail<3>() = w;
    return xi;
  }
  /// Adjoint: exp(Ad * xi) == (*this) * exp(xi) * inverse().
  Mat6 adjoint() const {
    Mat6 A = Mat6::Zero();
    const Mat3 R = rotation();
    A.block<3, 3>(0, 0) = R;
    A.block<3, 3>(0, 3) = hat(t_) * R;
    A.block<3, 3>(3, 3) = R;
    return A;
  }
  /// Geodesic interpolation: u = 0 gives a, u = 1 gives b.
  static SE3 interpolate(const SE3& a, const SE3& b, double u) {
    return a * SE3::exp(u * (a.inverse() * b).log());
  }
  template <typename T>
  Eigen::Matrix<T, 3, 1> cast_act(const Eigen::Matrix<T, 3, 1>& p) const {
    return q_.cast<T>() * p + t_.cast<T>();
  }
  bool isFinite() const { return q_.coeffs().allFinite() && t_.allFinite(); }

 private:
  Quat q_;
  Vec3 t_;
};

}  // namespace dsmloop
