// Sim(3) pose graph with GNC-TLS loop edges. The only translation unit of the loop module that
// includes ceres/ceres.h.
#include "dsmloop/loop/pose_graph.h"

#include <ceres/ceres.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "dsmloop/geometry/manifolds.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

namespace {

/// ad(x) of sim(3) for x = [rho, omega, sigma]: the matrix of the Lie bracket, [x, y] = ad(x) y.
Mat7 sim3ad(const Vec7& x) {
  const Vec3 rho = x.head<3>(), w = x.segment<3>(3);
  const double sigma = x[6];
  Mat7 A = Mat7::Zero();
  A.block<3, 3>(0, 0) = hat(w) + sigma * Mat3::Identity();
  A.block<3, 3>(0, 3) = hat(rho);
  A.block<3, 1>(0, 6) = -rho;
  A.block<3, 3>(3, 3) = hat(w);
  return A;
}

/// Inverse right Jacobian of Sim(3): log(exp(x) * exp(d)) = x + Jr^-1(x) d + O(d^2).
/// Series sum_n B_n (-ad x)^n / n! = I + ad/2 + ad^2/12 - ad^4/720 + ..., truncated where the terms
/// fall under 1e-15 (one or two terms for odometry-sized residuals). It converges while the
/// rotation angle and |sigma| stay below 2 pi, which covers every residual worth a Gauss-Newton
/// step; for larger ones (a wildly false loop) the Jacobian is only a direction and GNC gives that
/// edge a zero weight anyway.
Mat7 sim3RightJacobianInverse(const Vec7& x) {
  const Mat7 A = sim3ad(x);
  Mat7 J = Mat7::Identity() + 0.5 * A;
  const double n = A.lpNorm<Eigen::Infinity>();
  if (n < 1e-12) return J;
  // B_{2k} / (2k)! for k = 1..7
  static constexpr double kCoef[] = {1.0 / 12.0,       -1.0 / 720.0,         1.0 / 30240.0,
                                     -1.0 / 1209600.0, 1.0 / 47900160.0,     -691.0 / 1307674368000.0,
                                     1.0 / 74724249600.0};
  const Mat7 A2 = A * A;
  Mat7 P = A2;
  double pn = n * n;
  for (double c : kCoef) {
    J += c * P;
    pn *= n * n;
    if (std::abs(c) * pn < 1e-15) break;
    P = P * A2;
  }
  return J;
}

/// Residual sqrt(weight) * L^T * e of one edge, with the Jacobians with respect to the 8-double
/// Sim3 parameter blocks (the tangent Jacobian times the manifold's MinusJacobian, whose product
/// with PlusJacobian is the identity, so Ceres recovers the tangent Jacobian exactly).
class Sim3EdgeCost final : public ceres::SizedCostFunction<7, 8, 8> {
 public:
  Sim3EdgeCost(const Sim3& S_i_j, const Mat7& sqrt_information, const double* weight)
      : S_i_j_(S_i_j), sqrt_information_(sqrt_information), weight_(weight) {}

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Sim3 S_world_i = sim3FromParams(parameters[0]);
    const Sim3 S_world_j = sim3FromParams(parameters[1]);
    if (!(S_world_i.scale() > 0.0) || !(S_world_j.scale() > 0.0)) return false;
    const double sw = weight_ ? std::sqrt(*weight_) : 1.0;
    const bool want_j = jacobians && (jacobians[0] || jacobians[1]);
    Mat7 J_i, J_j;
    const Vec7 e = poseGraphResidual(S_world_i, S_world_j, S_i_j_, want_j ? &J_i : nullptr, want_j ? &J_j : nullptr);
    if (!e.allFinite()) return false;
    Eigen::Map<Vec7> r(residuals);
    r = sw * (sqrt_information_ * e);
    if (!want_j) return true;
    const Mat7 W = sw * sqrt_information_;
    static const Sim3Manifold manifold;
    for (int k = 0; k < 2; ++k) {
      if (!jacobians[k]) continue;
      Eigen::Matrix<double, 7, 8, Eigen::RowMajor> minus;
      manifold.MinusJacobian(parameters[k], minus.data());
      Eigen::Map<Eigen::Matrix<double, 7, 8, Eigen::RowMajor>> J(jacobians[k]);
      J = W * (k == 0 ? J_i : J_j) * minus;
    }
    return true;
  }

 private:
  Sim3 S_i_j_;
  Mat7 sqrt_information_;
  const double* weight_;  ///< GNC weight of a loop edge (owned by the optimiser), null: 1
};

/// Sim3Manifold whose Plus never fails on a huge delta: Ceres evaluates Plus(x, -gradient) for
/// its projected-gradient convergence test, and with informations of 1e4-1e6 that "step" asks for
/// scale changes of exp(1e4), which overflow, and Ceres then ends the solve as a failure. A delta
/// with a rotation over pi or a log-scale over 10 (x22000) is shortened to those bounds; no real LM
/// step comes near them, so the optimisation itself is unchanged.
class PoseGraphManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return Sim3Manifold::kAmbient; }
  int TangentSize() const override { return Sim3Manifold::kTangent; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    Vec7 d = Eigen::Map<const Vec7>(delta);
    if (!d.allFinite()) return false;
    const double f = std::max({1.0, d.segment<3>(3).norm() / M_PI, std::abs(d[6]) / 10.0});
    d /= f;
    return base_.Plus(x, d.data(), x_plus_delta);
  }
  bool PlusJacobian(const double* x, double* jacobian) const override { return base_.PlusJacobian(x, jacobian); }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override { return base_.Minus(y, x, y_minus_x); }
  bool MinusJacobian(const double* x, double* jacobian) const override { return base_.MinusJacobian(x, jacobian); }

 private:
  Sim3Manifold base_;
};

[[noreturn]] void bad(const std::string& what) { throw std::invalid_argument("optimisePoseGraph: " + what); }

bool finitePositive(const Sim3& S) { return S.isFinite() && S.scale() > 0.0; }

void validate(const std::vector<Sim3>& S_world_cam, const std::vector<PoseGraphEdge>& edges,
              const std::vector<int>& fixed_vertices) {
  const int n = static_cast<int>(S_world_cam.size());
  for (int v = 0; v < n; ++v) {
    if (!finitePositive(S_world_cam[v]))
      bad("vertex " + std::to_string(v) + " has a non-finite pose or a non-positive scale");
  }
  if (fixed_vertices.empty()) bad("no fixed vertex (at least one is needed as the gauge)");
  for (int f : fixed_vertices) {
    if (f < 0 || f >= n) bad("fixed vertex " + std::to_string(f) + " is not one of the " + std::to_string(n) + " vertices");
  }
  for (size_t k = 0; k < edges.size(); ++k) {
    const PoseGraphEdge& e = edges[k];
    const std::string name = "edge " + std::to_string(k) + " (" + std::to_string(e.i) + "-" + std::to_string(e.j) + ")";
    if (e.i < 0 || e.i >= n || e.j < 0 || e.j >= n)
      bad(name + " refers to a missing vertex (there are " + std::to_string(n) + ")");
    if (e.i == e.j) bad(name + " joins a vertex to itself");
    if (!finitePositive(e.S_i_j)) bad(name + " has a non-finite measurement or a non-positive scale");
    if (!e.information.allFinite() || !e.information.isApprox(e.information.transpose(), 1e-9))
      bad(name + " has a non-finite or non-symmetric information");
    Eigen::LLT<Mat7> llt(e.information);
    if (llt.info() != Eigen::Success) bad(name + " has an information that is not positive definite");
  }
}

/// TLS weight of Yang et al. (2020), eq. for the TLS surrogate: 1 inside, 0 outside, a ramp in the
/// band [mu/(mu+1), (mu+1)/mu] * barc2 that narrows as mu grows.
double tlsWeight(double r2, double barc2, double mu) {
  if (r2 >= (mu + 1.0) / mu * barc2) return 0.0;
  if (r2 <= mu / (mu + 1.0) * barc2) return 1.0;
  return std::clamp(std::sqrt(barc2 * mu * (mu + 1.0) / r2) - mu, 0.0, 1.0);
}

}  // namespace

Vec7 poseGraphResidual(const Sim3& S_world_i, const Sim3& S_world_j, const Sim3& S_i_j, Mat7* J_i, Mat7* J_j) {
  // E = S_i_j^-1 * S_world_i^-1 * S_world_j, e = log(E).
  // Right perturbation of j:  E * exp(d_j)                        -> de/dd_j =  Jr^-1(e)
  // Right perturbation of i:  S_i_j^-1 * exp(-d_i) * S_world_i^-1 * S_world_j
  //                         = E * exp(-Ad(S_world_j^-1 * S_world_i) d_i)  -> de/dd_i = -Jr^-1(e) Ad(...)
  const Sim3 S_i_world = S_world_i.inverse();
  const Sim3 E = S_i_j.inverse() * S_i_world * S_world_j;
  const Vec7 e = E.log();
  if (J_i || J_j) {
    const Mat7 Jr_inv = sim3RightJacobianInverse(e);
    if (J_j) *J_j = Jr_inv;
    if (J_i) *J_i = -Jr_inv * (S_world_j.inverse() * S_world_i).adjoint();
  }
  return e;
}

PoseGraphResult optimisePoseGraph(const std::vector<Sim3>& S_world_cam, const std::vector<PoseGraphEdge>& edges,
                                  const std::vector<int>& fixed_vertices, const PoseGraphOptions& options) {
  const Timer timer;
  options.check();
  validate(S_world_cam, edges, fixed_vertices);
  const int n_vertices = static_cast<int>(S_world_cam.size());
  const int n_edges = static_cast<int>(edges.size());

  // Parameter blocks, 8 doubles per vertex.
  std::vector<double> params(8 * static_cast<size_t>(n_vertices));
  for (int v = 0; v < n_vertices; ++v) toParams(S_world_cam[v], &params[8 * static_cast<size_t>(v)]);

  std::vector<double> weight(n_edges, 1.0);
  std::vector<int> loops;
  std::vector<Mat7> sqrt_info(n_edges);
  for (int k = 0; k < n_edges; ++k) {
    sqrt_info[k] = Eigen::LLT<Mat7>(edges[k].information).matrixL().transpose();  // L^T: (L^T)^T L^T = info
    if (edges[k].kind == PoseGraphEdgeKind::Loop) loops.push_back(k);
  }

  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  PoseGraphManifold manifold;
  for (int k = 0; k < n_edges; ++k) {
    const PoseGraphEdge& e = edges[k];
    auto* cost = new Sim3EdgeCost(e.S_i_j, sqrt_info[k], e.kind == PoseGraphEdgeKind::Loop ? &weight[k] : nullptr);
    problem.AddResidualBlock(cost, nullptr, &params[8 * static_cast<size_t>(e.i)], &params[8 * static_cast<size_t>(e.j)]);
  }
  for (int v = 0; v < n_vertices; ++v) {
    double* x = &params[8 * static_cast<size_t>(v)];
    if (problem.HasParameterBlock(x)) problem.SetManifold(x, &manifold);
  }
  for (int f : fixed_vertices) {
    double* x = &params[8 * static_cast<size_t>(f)];
    if (problem.HasParameterBlock(x)) problem.SetParameterBlockConstant(x);
  }

  PoseGraphResult result;
  auto chi2Of = [&](int k, const std::vector<double>& p) {
    const PoseGraphEdge& e = edges[k];
    const Vec7 r = sqrt_info[k] * poseGraphResidual(sim3FromParams(&p[8 * static_cast<size_t>(e.i)]),
                                                    sim3FromParams(&p[8 * static_cast<size_t>(e.j)]), e.S_i_j);
    return r.squaredNorm();
  };
  bool solver_ok = true;
  auto solve = [&](int iterations) {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
    so.num_threads = 1;
    so.max_num_iterations = iterations;
    so.function_tolerance = options.function_tolerance;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    result.solver_iterations += static_cast<int>(summary.iterations.size()) - 1;
    if (summary.termination_type == ceres::FAILURE || !std::isfinite(summary.final_cost)) solver_ok = false;
  };

  // The rollback rule (see PoseGraphOptions): the odometry / covisibility edges that break, and
  // their mean chi2, at the poses p.
  std::vector<double> input_params(8 * static_cast<size_t>(n_vertices));
  for (int v = 0; v < n_vertices; ++v) toParams(S_world_cam[v], &input_params[8 * static_cast<size_t>(v)]);
  std::vector<double> input_chi2(n_edges);
  for (int k = 0; k < n_edges; ++k) input_chi2[k] = chi2Of(k, input_params);
  int n_known = 0;
  for (const PoseGraphEdge& e : edges) n_known += e.kind == PoseGraphEdgeKind::Loop ? 0 : 1;
  auto odometryStats = [&](const std::vector<double>& p, int* broken) {
    double sum = 0;
    *broken = 0;
    for (int k = 0; k < n_edges; ++k) {
      if (edges[k].kind == PoseGraphEdgeKind::Loop) continue;
      const double c = chi2Of(k, p);
      sum += c;
      if (c > options.odometry_chi2_max && c > input_chi2[k]) ++*broken;
    }
    return n_known ? sum / n_known : 0.0;
  };
  auto odometryConsistent = [&](const std::vector<double>& p) {
    int broken = 0;
    const double mean = odometryStats(p, &broken);
    return broken <= options.odometry_max_broken_fraction * n_known && mean <= options.odometry_max_mean_chi2;
  };

  // ---- GNC-TLS over the loop edges (odometry and covisibility edges are known inliers).
  const double barc2 = options.tls_chi2;
  solve(options.initial_solver_iterations);
  std::vector<double> r2(loops.size());
  auto loopResiduals = [&] {
    for (size_t l = 0; l < loops.size(); ++l) r2[l] = chi2Of(loops[l], params);
  };
  std::vector<double> r2_joint;  // loop chi2 at the least-squares solution with every loop in
  if (!loops.empty() && solver_ok) {
    loopResiduals();
    r2_joint = r2;
    const double max_r2 = *std::max_element(r2.begin(), r2.end());
    if (max_r2 > barc2) {  // otherwise every loop is an inlier of the least-squares solution already
      // mu0 of Yang et al.: the TLS surrogate is then convex over the largest residual.
      double mu = barc2 / std::max(2.0 * max_r2 - barc2, 1e-12);
      for (int it = 0; it < options.gnc_max_iterations && solver_ok; ++it) {
        bool changed = false, binary = true;
        for (size_t l = 0; l < loops.size(); ++l) {
          const double w = tlsWeight(r2[l], barc2, mu);
          changed = changed || std::abs(w - weight[loops[l]]) > 1e-9;
          binary = binary && (w == 0.0 || w == 1.0);
          weight[loops[l]] = w;
        }
        ++result.gnc_iterations;
        if (binary && !changed && it > 0) break;  // the current solution is the one for these weights
        if (options.gnc_normalise_weights) {  // see PoseGraphOptions::gnc_normalise_weights
          double wmax = 0;
          for (int k : loops) wmax = std::max(wmax, weight[k]);
          if (wmax > 0) for (int k : loops) weight[k] /= wmax;
        }
        solve(options.gnc_solver_iterations);
        loopResiduals();
        mu *= options.gnc_mu_factor;
      }
    }
  }

  // ---- Recovery when GNC kept no loop at all. With known-inlier odometry, GNC-TLS starts from
  // loop weights of about barc / r * sqrt(mu0), tiny when every loop residual of the joint solution
  // is large, which happens when false loops contort it: the odometry then wins, the true loop's
  // residual returns to the full drift and its weight to 0 with the rest. So the rejected loops are
  // tried alone, in the order of their chi2 in the joint solution (smallest first), from the input
  // poses: the first one that ends below loop_chi2_max and leaves the odometry consistent (the
  // rollback rule below) is accepted. At most recovery_attempts solves; further loops stay out.
  int recovered = -1;
  if (!loops.empty() && solver_ok && options.recovery_attempts > 0 &&
      std::all_of(loops.begin(), loops.end(), [&](int k) { return weight[k] < 0.5; })) {
    std::vector<size_t> order(loops.size());
    for (size_t l = 0; l < order.size(); ++l) order[l] = l;
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return r2_joint[a] < r2_joint[b]; });
    const std::vector<double> gnc_params = params;
    for (int attempt = 0; attempt < options.recovery_attempts && attempt < static_cast<int>(order.size()); ++attempt) {
      const int k = loops[order[attempt]];
      for (int kk : loops) weight[kk] = kk == k ? 1.0 : 0.0;
      for (int v = 0; v < n_vertices; ++v) toParams(S_world_cam[v], &params[8 * static_cast<size_t>(v)]);
      solve(options.final_solver_iterations);
      ++result.recovery_solves;
      if (solver_ok && chi2Of(k, params) <= options.loop_chi2_max && odometryConsistent(params)) {
        recovered = k;
        break;
      }
      solver_ok = true;
    }
    if (recovered < 0) {
      for (int kk : loops) weight[kk] = 0.0;
      params = gnc_params;
    }
  }

  // ---- Decide each loop edge, final solve with the accepted ones at full weight.
  result.loop_inlier.assign(n_edges, true);
  result.loop_weight = weight;
  // Pass 0: the GNC decision (weight >= 0.5), solved at full weight. Pass 1: the chi2 gate on the
  // accepted loops, and re-admission of rejected loops whose chi2 at this solution is below
  // tls_chi2 (inliers by the TLS cost's own definition: GNC only approximates its minimum, and with
  // known-inlier odometry it can drop a true loop early; see the recovery note above); re-solved
  // when the set changed. Rejected loops stay in the problem at weight 0.
  for (int k : loops) {
    result.loop_inlier[k] = weight[k] >= 0.5;
    weight[k] = result.loop_inlier[k] ? 1.0 : 0.0;
  }
  if (solver_ok) solve(options.final_solver_iterations);
  if (solver_ok && options.readmit_loops) {
    bool changed = false;
    for (int k : loops) {
      const double c = chi2Of(k, params);
      const bool in = result.loop_inlier[k] ? c <= options.loop_chi2_max : c <= options.tls_chi2;
      changed = changed || in != result.loop_inlier[k];
      result.loop_inlier[k] = in;
      weight[k] = in ? 1.0 : 0.0;
    }
    if (changed) solve(options.final_solver_iterations);
  }
  // After the passes, an accepted loop may still fail the chi2 gate (a third solve is not worth it):
  // reject it without moving the poses again; the rollback rule then judges the result.
  for (int k : loops) {
    if (result.loop_inlier[k] && chi2Of(k, params) > options.loop_chi2_max) result.loop_inlier[k] = false;
  }
  for (int k : loops) (result.loop_inlier[k] ? result.accepted_loops : result.rejected_loops) += 1;

  // ---- Rollback rule on the odometry / covisibility edges.
  result.chi2.resize(n_edges);
  for (int k = 0; k < n_edges; ++k) result.chi2[k] = chi2Of(k, params);
  result.odometry_mean_chi2 = odometryStats(params, &result.odometry_broken);

  bool finite = solver_ok;
  for (double x : params) finite = finite && std::isfinite(x);
  if (!finite) {
    result.rolled_back = true;
    result.reason = "the solver failed or produced non-finite poses";
  } else if (!loops.empty() && result.accepted_loops == 0 && options.rollback_without_loops) {
    result.rolled_back = true;
    result.reason = "every loop edge was rejected (" + std::to_string(loops.size()) + ")";
  } else if (n_known > 0 && result.odometry_broken > options.odometry_max_broken_fraction * n_known) {
    result.rolled_back = true;
    result.reason = std::to_string(result.odometry_broken) + " of " + std::to_string(n_known) +
                    " odometry/covisibility edges exceed chi2 " + std::to_string(options.odometry_chi2_max) +
                    " after the correction";
  } else if (n_known > 0 && result.odometry_mean_chi2 > options.odometry_max_mean_chi2) {
    result.rolled_back = true;
    result.reason = "mean chi2 of the odometry/covisibility edges " + std::to_string(result.odometry_mean_chi2) +
                    " exceeds " + std::to_string(options.odometry_max_mean_chi2) + " after the correction";
  }

  if (result.rolled_back) {
    result.S_world_cam = S_world_cam;
    result.chi2 = input_chi2;
  } else {
    result.S_world_cam.resize(n_vertices);
    for (int v = 0; v < n_vertices; ++v) {
      // Fixed and unconnected vertices come back bit-identical.
      result.S_world_cam[v] = problem.HasParameterBlock(&params[8 * static_cast<size_t>(v)]) &&
                                      !problem.IsParameterBlockConstant(&params[8 * static_cast<size_t>(v)])
                                  ? sim3FromParams(&params[8 * static_cast<size_t>(v)])
                                  : S_world_cam[v];
    }
  }
  result.time_ms = timer.elapsedMs();
  return result;
}

}  // namespace dsmloop
