#include "dsmloop/geometry/umeyama.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "dsmloop/util/error.h"

namespace dsmloop {

UmeyamaResult umeyamaAlignment(const std::vector<Vec3>& a, const std::vector<Vec3>& b, bool with_scale) {
  if (a.size() != b.size()) throw std::invalid_argument("umeyamaAlignment: point sets differ in size");
  if (a.empty()) throw std::invalid_argument("umeyamaAlignment: no points");
  const double n = static_cast<double>(a.size());
  Vec3 mean_a = Vec3::Zero(), mean_b = Vec3::Zero();
  for (size_t i = 0; i < a.size(); ++i) {
    mean_a += a[i];
    mean_b += b[i];
  }
  mean_a /= n;
  mean_b /= n;
  double var_a = 0.0;
  Mat3 cov = Mat3::Zero();  // (1/n) sum (b_i - mean_b)(a_i - mean_a)^T
  for (size_t i = 0; i < a.size(); ++i) {
    const Vec3 da = a[i] - mean_a;
    var_a += da.squaredNorm();
    cov += (b[i] - mean_b) * da.transpose();
  }
  var_a /= n;
  cov /= n;

  Eigen::JacobiSVD<Mat3> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Mat3& U = svd.matrixU();
  const Mat3& V = svd.matrixV();
  const Vec3 d = svd.singularValues();
  Vec3 sdiag(1.0, 1.0, 1.0);
  if (U.determinant() * V.determinant() < 0.0) sdiag[2] = -1.0;
  const Mat3 R = U * sdiag.asDiagonal() * V.transpose();

  double s = 1.0;
  if (with_scale) {
    if (!(var_a > 0.0))
      throw InputError("Umeyama alignment: all points coincide, the scale is undefined");
    s = d.dot(sdiag) / var_a;
  }
  const Vec3 t = mean_b - s * (R * mean_a);

  UmeyamaResult res;
  res.S_b_a = Sim3(Quat(R), t, s);
  // Rank of the covariance below 2 (collinear or coincident points): rotation about the line is free.
  res.degenerate = !(d[0] > 0.0) || !(d[1] > 1e-10 * d[0]);
  double sse = 0.0;
  for (size_t i = 0; i < a.size(); ++i) sse += (b[i] - res.S_b_a * a[i]).squaredNorm();
  res.rmse = std::sqrt(sse / n);
  return res;
}

}  // namespace dsmloop
