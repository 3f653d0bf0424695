// Robust Sim(3) refinement between two keyframes (the only translation unit of loop/ with Ceres).
#include <ceres/ceres.h>

#include <cmath>
#include <memory>

#include "dsmloop/geometry/manifolds.h"
#include "dsmloop/loop/sim3_verify.h"

namespace dsmloop {

void Sim3RefineOptions::check() const {
  requireOption(std::isfinite(huber_px) && huber_px > 0, "sim3_refine.huber_px", "must be > 0");
  requireOption(std::isfinite(inlier_px) && inlier_px > 0, "sim3_refine.inlier_px", "must be > 0");
  requireOption(std::isfinite(depth_rel_sigma) && depth_rel_sigma > 0, "sim3_refine.depth_rel_sigma", "must be > 0");
  requireOption(std::isfinite(inlier_depth_sigmas) && inlier_depth_sigmas > 0, "sim3_refine.inlier_depth_sigmas",
                "must be > 0");
  requireOption(max_iterations >= 1, "sim3_refine.max_iterations", "must be >= 1");
}

namespace {

/// Query point (query camera frame, query map units) through S into the match image.
struct ReprojectIntoMatch {
  ReprojectIntoMatch(const Vec3& X_query, const Vec2& px_match, const PinholeCamera& cam, double w)
      : X(X_query), px(px_match), c(cam), weight(w) {}
  template <typename T>
  bool operator()(const T* S, T* r) const {
    const Eigen::Matrix<T, 3, 1> p = sim3ParamsAct(S, Eigen::Matrix<T, 3, 1>(T(X.x()), T(X.y()), T(X.z())));
    if (!(p.z() > T(1e-9))) return false;
    r[0] = (T(c.fx) * p.x() / p.z() + T(c.cx) - T(px.x())) * T(weight);
    r[1] = (T(c.fy) * p.y() / p.z() + T(c.cy) - T(px.y())) * T(weight);
    return true;
  }
  Vec3 X;
  Vec2 px;
  PinholeCamera c;
  double weight;  ///< residual = pixels * weight
};

/// S^-1 x = (1/s) R^T (x - t): match point into the query image.
template <typename T>
Eigen::Matrix<T, 3, 1> sim3ParamsInverseAct(const T* x, const Eigen::Matrix<T, 3, 1>& p) {
  const Eigen::Quaternion<T> q = Eigen::Quaternion<T>(x[3], x[0], x[1], x[2]).normalized();
  return (q.conjugate() * (p - Eigen::Matrix<T, 3, 1>(x[4], x[5], x[6]))) / x[7];
}

struct ReprojectIntoQuery {
  ReprojectIntoQuery(const Vec3& X_match, const Vec2& px_query, const PinholeCamera& cam, double w)
      : X(X_match), px(px_query), c(cam), weight(w) {}
  template <typename T>
  bool operator()(const T* S, T* r) const {
    const Eigen::Matrix<T, 3, 1> p = sim3ParamsInverseAct(S, Eigen::Matrix<T, 3, 1>(T(X.x()), T(X.y()), T(X.z())));
    if (!(p.z() > T(1e-9))) return false;
    r[0] = (T(c.fx) * p.x() / p.z() + T(c.cx) - T(px.x())) * T(weight);
    r[1] = (T(c.fy) * p.y() / p.z() + T(c.cy) - T(px.y())) * T(weight);
    return true;
  }
  Vec3 X;
  Vec2 px;
  PinholeCamera c;
  double weight;  ///< residual = pixels * weight
};

/// (S * X_query - X_match) / (depth_rel_sigma * |X_match|): in depth sigmas ("pixel equivalents").
struct PointToPoint {
  PointToPoint(const Vec3& X_query, const Vec3& X_match, double sigma, double w)
      : Xq(X_query), Xm(X_match), inv_sigma(w / (sigma * X_match.norm())) {}
  template <typename T>
  bool operator()(const T* S, T* r) const {
    const Eigen::Matrix<T, 3, 1> p = sim3ParamsAct(S, Eigen::Matrix<T, 3, 1>(T(Xq.x()), T(Xq.y()), T(Xq.z())));
    for (int k = 0; k < 3; ++k) r[k] = (p[k] - T(Xm[k])) * T(inv_sigma);
    return true;
  }
  Vec3 Xq, Xm;
  double inv_sigma;
};

struct Terms {
  bool has_q = false, has_m = false;
  Vec3 Xq = Vec3::Zero(), Xm = Vec3::Zero();
};

/// Residual norms of one correspondence under S; a missing term gives 0 and does not count.
struct Residuals {
  double into_match = 0, into_query = 0, point = 0;
  int reproj_terms = 0;
  bool valid = true;
};

Residuals evaluate(const double* S, const Terms& t, const Sim3Correspondence& c, const PinholeCamera& cq,
                   const PinholeCamera& cm, const Sim3RefineOptions& o) {
  Residuals out;
  double r[3];
  if (t.has_q) {
    if (!ReprojectIntoMatch(t.Xq, c.px_match, cm, 1.0)(S, r)) out.valid = false;
    else out.into_match = std::hypot(r[0], r[1]);
    ++out.reproj_terms;
  }
  if (t.has_m) {
    if (!ReprojectIntoQuery(t.Xm, c.px_query, cq, 1.0)(S, r)) out.valid = false;
    else out.into_query = std::hypot(r[0], r[1]);
    ++out.reproj_terms;
  }
  if (t.has_q && t.has_m) {
    PointToPoint(t.Xq, t.Xm, o.depth_rel_sigma, 1.0)(S, r);
    out.point = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  }
  return out;
}

bool isInlier(const Residuals& r, const Sim3RefineOptions& o) {
  return r.valid && r.reproj_terms > 0 && r.into_match <= o.inlier_px && r.into_query <= o.inlier_px &&
         r.point <= o.inlier_depth_sigmas;
}

/// One robust solve over the correspondences flagged in `use`. Returns false if nothing was added
/// or the solver reports failure.
bool solve(double* S, const std::vector<Terms>& terms, const std::vector<Sim3Correspondence>& corr,
           const std::vector<bool>& use, const PinholeCamera& cq, const PinholeCamera& cm,
           const Sim3RefineOptions& o) {
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  problem.AddParameterBlock(S, 8, new Sim3Manifold());
  // The solver sees residuals in units of the focal length (pixels * w), not pixels: Ceres tests
  // convergence with Plus(x, -gradient), and pixel-sized gradients of a few hundred terms
  // (~1e5) overflow exp() in Sim3Manifold::Plus and end the solve. The minimum is the same.
  const double w = 4.0 / (cq.fx + cq.fy + cm.fx + cm.fy);
  // One loss object per residual block keeps ownership simple (Ceres deletes each once).
  int blocks = 0;
  for (size_t i = 0; i < corr.size(); ++i) {
    if (!use[i]) continue;
    const Terms& t = terms[i];
    if (t.has_q) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectIntoMatch, 2, 8>(
                                   new ReprojectIntoMatch(t.Xq, corr[i].px_match, cm, w)),
                               new ceres::HuberLoss(o.huber_px * w), S);
      ++blocks;
    }
    if (t.has_m) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<ReprojectIntoQuery, 2, 8>(
                                   new ReprojectIntoQuery(t.Xm, corr[i].px_query, cq, w)),
                               new ceres::HuberLoss(o.huber_px * w), S);
      ++blocks;
    }
    if (t.has_q && t.has_m) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PointToPoint, 3, 8>(
                                   new PointToPoint(t.Xq, t.Xm, o.depth_rel_sigma, w)),
                               new ceres::HuberLoss(o.huber_px * w), S);
      ++blocks;
    }
  }
  if (blocks == 0) return false;
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;  // deterministic, and the loop thread should not take both cores
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  return summary.IsSolutionUsable() && std::isfinite(S[7]) && S[7] > 0;
}

}  // namespace

Sim3RefineResult refineSim3(const PinholeCamera& camera_query, const PinholeCamera& camera_match,
                            const std::vector<Sim3Correspondence>& correspondences, const Sim3& S_init,
                            const Sim3RefineOptions& options) {
  options.check();
  Sim3RefineResult res;
  res.S_match_query = S_init;
  res.inlier.assign(correspondences.size(), false);
  if (correspondences.empty() || !S_init.isFinite() || !(S_init.scale() > 0)) return res;

  std::vector<Terms> terms(correspondences.size());
  std::vector<bool> use(correspondences.size(), false);
  for (size_t i = 0; i < correspondences.size(); ++i) {
    const Sim3Correspondence& c = correspondences[i];
    Terms& t = terms[i];
    t.has_q = std::isfinite(c.idepth_query) && c.idepth_query > 0 && c.px_query.allFinite() && c.px_match.allFinite();
    t.has_m = std::isfinite(c.idepth_match) && c.idepth_match > 0 && c.px_query.allFinite() && c.px_match.allFinite();
    if (t.has_q) t.Xq = camera_query.unproject(c.px_query) / c.idepth_query;
    if (t.has_m) t.Xm = camera_match.unproject(c.px_match) / c.idepth_match;
    use[i] = t.has_q || t.has_m;
  }

  double S[8];
  toParams(S_init, S);
  if (!solve(S, terms, correspondences, use, camera_query, camera_match, options)) return res;

  // Drop the outliers of the first solve and solve again on the inliers only.
  int kept = 0;
  for (size_t i = 0; i < correspondences.size(); ++i) {
    if (!use[i]) continue;
    use[i] = isInlier(evaluate(S, terms[i], correspondences[i], camera_query, camera_match, options), options);
    kept += use[i];
  }
  if (kept == 0) {  // the solve worked, nothing fits: a valid answer with no inliers
    res.S_match_query = sim3FromParams(S);
    res.ok = true;
    return res;
  }
  if (!solve(S, terms, correspondences, use, camera_query, camera_match, options)) return res;

  res.S_match_query = sim3FromParams(S);
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < correspondences.size(); ++i) {
    if (!terms[i].has_q && !terms[i].has_m) continue;
    const Residuals r = evaluate(S, terms[i], correspondences[i], camera_query, camera_match, options);
    if (!isInlier(r, options)) continue;
    res.inlier[i] = true;
    ++res.inliers;
    if (terms[i].has_q) { sum += r.into_match; ++n; }
    if (terms[i].has_m) { sum += r.into_query; ++n; }
  }
  res.mean_residual_px = n ? sum / n : 0.0;
  res.ok = true;
  return res;
}

}  // namespace dsmloop
