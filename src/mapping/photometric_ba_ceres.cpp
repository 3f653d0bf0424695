#include "dsmloop/mapping/photometric_ba_ceres.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <deque>
#include <memory>

#include "dsmloop/geometry/manifolds.h"

namespace dsmloop {

namespace {
// Huber on each residual, times its gradient weight, written as a square root so that Ceres's
// squared norm is exactly the hand-written BA's energy: r~ = sign(r) sqrt(w rho(r)).
struct SqrtRobust {
  double r, dr;  // transformed residual and d r~ / d r
};
SqrtRobust sqrtRobust(double r, double w, double huber) {
  const double sw = std::sqrt(w), ar = std::abs(r);
  if (ar < huber) return {sw * r, sw};
  const double s = std::sqrt(huber * (2 * ar - huber));
  return {sw * std::copysign(s, r), sw * huber / s};
}

// One observation: parameter blocks T_world_host (7), T_world_target (7), host (a, b), target
// (a, b), host inverse depth. The manifold perturbs T_world_cam on the right, T_wc <- T_wc exp(d),
// which is T_cw <- exp(-d) T_cw: minus the BA's left perturbation of T_cw.
class PhotometricCost final : public ceres::SizedCostFunction<kPatternSize, 7, 7, 2, 2, 1> {
 public:
  PhotometricCost(const MapPoint* p, const Keyframe* host, const Keyframe* target, const PinholeCamera* cam,
                  const BundleAdjustmentOptions* o)
      : p_(p), host_(host), target_(target), cam_(cam), o_(o) {}

  bool Evaluate(double const* const* x, double* residuals, double** jac) const override {
    const ObservationJacobian J = observationJacobian(*p_, x[4][0], *host_, se3FromParams(x[0]), AffineLight{x[2][0], x[2][1]},
                                                      *target_, se3FromParams(x[1]), AffineLight{x[3][0], x[3][1]}, *cam_, *o_);
    if (!J.valid) {
      // Left the image: the hand-written BA's constant penalty.
      for (int k = 0; k < kPatternSize; ++k) residuals[k] = o_->outlier_rms;
      if (jac)
        for (int b = 0; b < 5; ++b)
          if (jac[b]) std::fill(jac[b], jac[b] + kPatternSize * parameter_block_sizes()[static_cast<size_t>(b)], 0.0);
      return true;
    }
    Eigen::Matrix<double, kPatternSize, 1> d;
    for (int k = 0; k < kPatternSize; ++k) {
      const SqrtRobust s = sqrtRobust(J.residuals[k], J.grad_weight[k], o_->huber_px);
      residuals[k] = s.r;
      d[k] = s.dr;
    }
    if (!jac) return true;
    using RowMat87 = Eigen::Matrix<double, kPatternSize, 7, Eigen::RowMajor>;
    auto pose = [&](int b, const Eigen::Matrix<double, kPatternSize, 8>& Jf) {
      if (!jac[b]) return;
      Eigen::Matrix<double, 6, 7, Eigen::RowMajor> M;
      SE3Manifold().MinusJacobian(x[b], M.data());
      Eigen::Map<RowMat87> out(jac[b]);
      out = (-(d.asDiagonal() * Jf.leftCols<6>())) * M;
    };
    pose(0, J.J_host);
    pose(1, J.J_target);
    auto affine = [&](int b, const Eigen::Matrix<double, kPatternSize, 8>& Jf) {
      if (!jac[b]) return;
      Eigen::Map<Eigen::Matrix<double, kPatternSize, 2, Eigen::RowMajor>> out(jac[b]);
      out = d.asDiagonal() * Jf.rightCols<2>();
    };
    affine(2, J.J_host);
    affine(3, J.J_target);
    if (jac[4]) {
      Eigen::Map<Eigen::Matrix<double, kPatternSize, 1>> out(jac[4]);
      out = d.asDiagonal() * J.J_idepth;
    }
    return true;
  }

 private:
  const MapPoint* p_;
  const Keyframe *host_, *target_;
  const PinholeCamera* cam_;
  const BundleAdjustmentOptions* o_;
};

class AffinePrior final : public ceres::SizedCostFunction<2, 2> {
 public:
  AffinePrior(double wa, double wb) : sa_(std::sqrt(wa)), sb_(std::sqrt(wb)) {}
  bool Evaluate(double const* const* x, double* r, double** jac) const override {
    r[0] = sa_ * x[0][0];
    r[1] = sb_ * x[0][1];
    if (jac && jac[0]) {
      jac[0][0] = sa_; jac[0][1] = 0;
      jac[0][2] = 0; jac[0][3] = sb_;
    }
    return true;
  }

 private:
  double sa_, sb_;
};
}  // namespace

BundleAdjustmentReport bundleAdjustCeres(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                         const BundleAdjustmentOptions& o, size_t targets_only,
                                         const CeresBundleAdjustmentOptions& co) {
  BundleAdjustmentReport rep;
  const size_t nf = window.size();
  if (nf < 2) return rep;
  size_t n_free = 0;
  for (const Keyframe* k : window) n_free += k->fixed ? 0 : 1;
  if (n_free == 0) return rep;
  std::vector<std::array<double, 7>> pose(nf);
  std::vector<std::array<double, 2>> light(nf);
  for (size_t i = 0; i < nf; ++i) {
    toParams(window[i]->T_world_cam, pose[i].data());
    light[i] = {window[i]->light.a, window[i]->light.b};
  }
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  SE3Manifold manifold;
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (size_t i = 0; i < nf; ++i) {
    problem.AddParameterBlock(pose[i].data(), 7, &manifold);
    problem.AddParameterBlock(light[i].data(), 2);
    problem.AddResidualBlock(new AffinePrior(o.affine_prior_a, o.affine_prior_b), nullptr, light[i].data());
    if (window[i]->fixed) {
      problem.SetParameterBlockConstant(pose[i].data());
      problem.SetParameterBlockConstant(light[i].data());
    }
    ordering->AddElementToGroup(pose[i].data(), 1);
    ordering->AddElementToGroup(light[i].data(), 1);
  }
  // The points and their observations; the mask as in bundleAdjust: an observation whose
  // energy at the initial state is above outlier_rms^2 per residual is left out.
  struct PointVar {
    MapPoint* p;
    double idepth;
  };
  std::deque<PointVar> vars;  // stable addresses: Ceres holds pointers to the inverse depths
  const size_t n_hosts = nf - std::min(targets_only, nf);
  for (size_t h = 0; h < n_hosts; ++h)
    for (MapPoint& p : window[h]->points) {
      if (p.outlier) continue;
      vars.push_back({&p, p.idepth});
      ++rep.points;
      double* id = &vars.back().idepth;
      bool added = false;
      for (size_t t = 0; t < nf; ++t) {
        if (t == h) continue;
        const ObservationJacobian J = observationJacobian(p, *window[h], *window[t], cam, o);
        if (!J.valid || J.energy > o.outlier_rms * o.outlier_rms * kPatternSize) continue;
        if (!added) {
          problem.AddParameterBlock(id, 1);
          ordering->AddElementToGroup(id, 0);
          added = true;
        }
        problem.AddResidualBlock(new PhotometricCost(&p, window[h], window[t], &cam, &o), nullptr, pose[h].data(),
                                 pose[t].data(), light[h].data(), light[t].data(), id);
        rep.residuals += kPatternSize;
      }
    }
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = co.dense_schur ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
  so.linear_solver_ordering = ordering;
  so.max_num_iterations = o.iterations;
  so.function_tolerance = co.function_tolerance < 0 ? o.min_relative_decrease : co.function_tolerance;
  so.num_threads = co.threads;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  rep.iterations = static_cast<int>(summary.iterations.size()) - 1;
  rep.initial_energy = 2 * summary.initial_cost;
  rep.final_energy = 2 * summary.final_cost;
  rep.passes = summary.num_residual_evaluations;
  for (size_t i = 0; i < nf; ++i) {
    if (window[i]->fixed) continue;
    window[i]->T_world_cam = se3FromParams(pose[i].data());
    window[i]->light = {light[i][0], light[i][1]};
  }
  for (const PointVar& v : vars) v.p->idepth = static_cast<float>(v.idepth);
  return rep;
}

}  // namespace dsmloop
