// The pose graph's Levenberg-Marquardt solver and the residual of an edge with its Jacobians.
#include "pose_graph_solver.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>

namespace dsmloop {

namespace {

/// A matrix of the form of ad(x) of sim(3) and of its powers, [[X, Y, z], [0, W, 0], [0, 0, 0]],
/// kept as its nonzero blocks (3x3 X, Y, W and the 3-vector z). Sums and products keep the form,
/// so the Jacobian series below runs on the blocks: a third of the arithmetic of 7x7 products.
struct AdForm {
  Mat3 X, Y, W;
  Vec3 z;

  /// ad(x) for x = [rho, omega, sigma]: the matrix of the Lie bracket, [x, y] = ad(x) y.
  static AdForm ad(const Vec7& x) {
    const Vec3 rho = x.head<3>(), w = x.segment<3>(3);
    return {hat(w) + x[6] * Mat3::Identity(), hat(rho), hat(w), -rho};
  }
  AdForm operator*(const AdForm& b) const { return {X * b.X, X * b.Y + Y * b.W, W * b.W, X * b.z}; }
  void addScaled(double c, const AdForm& b) {
    X += c * b.X;
    Y += c * b.Y;
    W += c * b.W;
    z += c * b.z;
  }
  double maxAbs() const {
    return std::max({X.cwiseAbs().maxCoeff(), Y.cwiseAbs().maxCoeff(), W.cwiseAbs().maxCoeff(), z.cwiseAbs().maxCoeff()});
  }
};

/// Inverse right Jacobian of Sim(3): log(exp(x) * exp(d)) = x + Jr^-1(x) d + O(d^2).
/// Series sum_n B_n (-ad x)^n / n! = I + ad/2 + ad^2/12 - ad^4/720 + ..., truncated where the terms
/// fall under 1e-15 (one or two terms for odometry-sized residuals). It converges while the
/// rotation angle and |sigma| stay below 2 pi, which covers every residual worth a Gauss-Newton
/// step; for larger ones (a wildly false loop) the Jacobian is only a direction and GNC gives that
/// edge a zero weight anyway.
Mat7 sim3RightJacobianInverse(const Vec7& x) {
  const AdForm A = AdForm::ad(x);
  // J = I + A/2 + sum_k c_k A^2k in A's form, the identity's last diagonal entry aside.
  AdForm J{Mat3::Identity() + 0.5 * A.X, 0.5 * A.Y, Mat3::Identity() + 0.5 * A.W, 0.5 * A.z};
  const double n = A.maxAbs();
  if (n >= 1e-12) {
    // B_{2k} / (2k)! for k = 1..7
    static constexpr double kCoef[] = {1.0 / 12.0,       -1.0 / 720.0,         1.0 / 30240.0,
                                       -1.0 / 1209600.0, 1.0 / 47900160.0,     -691.0 / 1307674368000.0,
                                       1.0 / 74724249600.0};
    const AdForm A2 = A * A;
    AdForm P = A2;
    double pn = n * n;
    for (double c : kCoef) {
      J.addScaled(c, P);
      pn *= n * n;
      if (std::abs(c) * pn < 1e-15) break;
      P = P * A2;
    }
  }
  Mat7 M = Mat7::Zero();
  M.block<3, 3>(0, 0) = J.X;
  M.block<3, 3>(0, 3) = J.Y;
  M.block<3, 1>(0, 6) = J.z;
  M.block<3, 3>(3, 3) = J.W;
  M(6, 6) = 1.0;
  return M;
}

/// log(E), E = S_i_j^-1 * S_world_i^-1 * S_world_j: the unweighted residual of an edge, from the
/// inverses of the measurement and of vertex i (which the solver computes once per edge and once
/// per vertex rather than once per edge evaluation).
Vec7 edgeError(const Sim3& S_i_world, const Sim3& S_world_j, const Sim3& S_j_i_measured) {
  const Sim3 E = S_j_i_measured * S_i_world * S_world_j;
  return E.log();
}

/// The two factors of an edge's Jacobians (derivation in poseGraphResidual): de/dd_j = Jr^-1(e)
/// and de/dd_i = -Jr^-1(e) * Ad(S_world_j^-1 * S_world_i). Kept apart so that the normal
/// equations can use them without forming de/dd_i.
struct EdgeJacobianFactors {
  Mat7 Jr_inv;  ///< de/dd_j
  Mat7 Ad_j_i;  ///< Ad(S_world_j^-1 * S_world_i)
};

EdgeJacobianFactors jacobianFactors(const Vec7& e, const Sim3& S_world_i, const Sim3& S_j_world) {
  return {sim3RightJacobianInverse(e), (S_j_world * S_world_i).adjoint()};
}

/// x * exp(delta), false when the result is not finite or has no positive scale. A delta with a
/// rotation over pi or a log-scale over 10 (x22000) is shortened to those bounds: the gradient
/// test moves by the whole gradient, which with informations of 1e4-1e6 asks for scale changes of
/// exp(1e4); no Levenberg-Marquardt step comes near the bounds, so the optimisation is unchanged.
bool retract(const Sim3& x, const Vec7& delta, Sim3* out) {
  if (!delta.allFinite() || !(x.scale() > 0.0) || !std::isfinite(x.scale())) return false;
  const double f = std::max({1.0, delta.segment<3>(3).norm() / M_PI, std::abs(delta[6]) / 10.0});
  *out = x * Sim3::exp(delta / f);
  return out->isFinite() && out->scale() > 0.0;
}

/// The coordinates the stopping tests measure in: quaternion (x, y, z, w), translation, scale.
Eigen::Matrix<double, 8, 1> ambient(const Sim3& S) {
  Eigen::Matrix<double, 8, 1> a;
  a << S.quat().coeffs(), S.translation(), S.scale();
  return a;
}

}  // namespace

Vec7 poseGraphResidual(const Sim3& S_world_i, const Sim3& S_world_j, const Sim3& S_i_j, Mat7* J_i, Mat7* J_j) {
  // E = S_i_j^-1 * S_world_i^-1 * S_world_j, e = log(E).
  // Right perturbation of j:  E * exp(d_j)                        -> de/dd_j =  Jr^-1(e)
  // Right perturbation of i:  S_i_j^-1 * exp(-d_i) * S_world_i^-1 * S_world_j
  //                         = E * exp(-Ad(S_world_j^-1 * S_world_i) d_i)  -> de/dd_i = -Jr^-1(e) Ad(...)
  const Vec7 e = edgeError(S_world_i.inverse(), S_world_j, S_i_j.inverse());
  if (J_i || J_j) {
    const EdgeJacobianFactors f = jacobianFactors(e, S_world_i, S_world_j.inverse());
    if (J_j) *J_j = f.Jr_inv;
    if (J_i) *J_i = -f.Jr_inv * f.Ad_j_i;
  }
  return e;
}

EdgeWhitening::EdgeWhitening(const std::vector<PoseGraphEdge>& edges)
    : diagonal_(edges.size(), Vec7::Zero()), full_index_(edges.size(), -1) {
  for (size_t k = 0; k < edges.size(); ++k) {
    const Mat7& info = edges[k].information;
    const Mat7 sqrt_info = Eigen::LLT<Mat7>(info).matrixL().transpose();  // L^T: (L^T)^T L^T = info
    if (info == Mat7(info.diagonal().asDiagonal())) {
      diagonal_[k] = sqrt_info.diagonal();
    } else {
      full_index_[k] = static_cast<int>(full_.size());
      full_.push_back(sqrt_info);
    }
  }
}

PoseGraphSolver::PoseGraphSolver(const std::vector<PoseGraphEdge>& edges, const EdgeWhitening& whitening,
                                 const std::vector<int>& fixed_vertices, int n_vertices)
    : edges_(edges),
      whitening_(whitening),
      free_index_(freeIndices(edges, fixed_vertices, n_vertices)),
      cholesky_(freeCount(free_index_), freePairs(edges, free_index_)) {
  free_vertex_.resize(cholesky_.blocks());
  for (int v = 0; v < n_vertices; ++v) {
    if (free_index_[v] >= 0) free_vertex_[free_index_[v]] = v;
  }
  for (int f = 0; f < cholesky_.blocks(); ++f) diagonal_slot_.push_back(cholesky_.slot(f, f).index);
  for (int k = 0; k < static_cast<int>(edges.size()); ++k) {
    const int fi = free_index_[edges[k].i], fj = free_index_[edges[k].j];
    if (fi < 0 && fj < 0) continue;  // between constant vertices: no influence on the solution
    const BlockSparseCholesky::Slot ij = fi >= 0 && fj >= 0 ? cholesky_.slot(fi, fj) : BlockSparseCholesky::Slot{};
    terms_.push_back({k, fi, fj, ij, edges[k].S_i_j.inverse()});
  }
}

std::vector<int> PoseGraphSolver::freeIndices(const std::vector<PoseGraphEdge>& edges,
                                              const std::vector<int>& fixed_vertices, int n_vertices) {
  std::vector<int> index(n_vertices, -1);
  for (const PoseGraphEdge& e : edges) index[e.i] = index[e.j] = 0;
  for (int f : fixed_vertices) index[f] = -1;
  int next = 0;
  for (int& i : index) {
    if (i == 0) i = next++;
  }
  return index;
}

std::vector<std::pair<int, int>> PoseGraphSolver::freePairs(const std::vector<PoseGraphEdge>& edges,
                                                            const std::vector<int>& free_index) {
  std::vector<std::pair<int, int>> pairs;
  for (const PoseGraphEdge& e : edges) {
    if (free_index[e.i] >= 0 && free_index[e.j] >= 0) pairs.emplace_back(free_index[e.i], free_index[e.j]);
  }
  return pairs;
}

bool PoseGraphSolver::evaluate(const std::vector<Sim3>& x, const std::vector<double>& weight, Evaluation* ev) const {
  ev->inverse.resize(x.size());
  for (size_t v = 0; v < x.size(); ++v) ev->inverse[v] = x[v].inverse();
  ev->residual.resize(terms_.size());
  ev->chi2.resize(terms_.size());
  for (size_t t = 0; t < terms_.size(); ++t) {
    const PoseGraphEdge& e = edges_[terms_[t].edge];
    if (!(x[e.i].scale() > 0.0) || !(x[e.j].scale() > 0.0)) return false;
    Vec7& r = ev->residual[t];
    r = edgeError(ev->inverse[e.i], x[e.j], terms_[t].S_j_i_measured);
    if (!r.allFinite()) return false;  // also for a rejected loop at weight 0
    ev->chi2[t] = whitening_.chi2(terms_[t].edge, r);
  }
  return reweigh(weight, ev);
}

bool PoseGraphSolver::reweigh(const std::vector<double>& weight, Evaluation* ev) const {
  double sum = 0;
  for (size_t t = 0; t < terms_.size(); ++t) sum += weight[terms_[t].edge] * ev->chi2[t];
  ev->cost = 0.5 * sum;
  return std::isfinite(ev->cost);
}

bool PoseGraphSolver::reuseLastSolve(const std::vector<Sim3>& poses, const std::vector<double>& weight,
                                     bool* gradient_converged) {
  if (!last_solve_valid_) return false;
  for (size_t v = 0; v < poses.size(); ++v) {
    const Sim3 &a = poses[v], &b = x_[v];
    if (a.quat().coeffs() != b.quat().coeffs() || a.translation() != b.translation() || a.scale() != b.scale())
      return false;
  }
  if (!reweigh(weight, &at_x_)) return false;
  if ((weight != last_weight_ || !h_assembled_) && !linearise(x_, at_x_, weight, &gradient_converged_)) return false;
  *gradient_converged = gradient_converged_;
  return true;
}

bool PoseGraphSolver::linearise(const std::vector<Sim3>& x, const Evaluation& ev, const std::vector<double>& weight,
                                bool* gradient_converged) {
  assemble(x, ev, weight);
  return gradientTest(x, gradient_converged);
}

void PoseGraphSolver::assemble(const std::vector<Sim3>& x, const Evaluation& ev, const std::vector<double>& weight) {
  cholesky_.clear();
  std::vector<Mat7>& H = cholesky_.matrix();
  g_ = Eigen::VectorXd::Zero(7 * static_cast<Eigen::Index>(cholesky_.blocks()));
  for (size_t k = 0; k < terms_.size(); ++k) {
    const Term& t = terms_[k];
    const PoseGraphEdge& e = edges_[t.edge];
    const double w = weight[t.edge];
    if (w == 0.0) continue;  // a rejected loop: no contribution
    const Vec7& r = ev.residual[k];
    const EdgeJacobianFactors f = jacobianFactors(r, x[e.i], ev.inverse[e.j]);
    // With J_j = Jr^-1 and J_i = -Jr^-1 Ad: H_jj = J_j^T W J_j, H_ij = -Ad^T H_jj, H_ii = -H_ij Ad.
    const Mat7 WJ = whitening_.isDiagonal(t.edge) ? Mat7(w * (e.information.diagonal().asDiagonal() * f.Jr_inv))
                                           : Mat7(w * (e.information * f.Jr_inv));
    const Mat7 H_jj = f.Jr_inv.transpose() * WJ;
    const Mat7 H_ij = -f.Ad_j_i.transpose() * H_jj;
    const Vec7 g_j = WJ.transpose() * r;
    if (t.fi >= 0) {
      H[diagonal_slot_[t.fi]].noalias() -= H_ij * f.Ad_j_i;
      g_.segment<7>(7 * t.fi).noalias() -= f.Ad_j_i.transpose() * g_j;
    }
    if (t.fj >= 0) {
      H[diagonal_slot_[t.fj]] += H_jj;
      g_.segment<7>(7 * t.fj) += g_j;
    }
    if (t.fi >= 0 && t.fj >= 0) {
      if (t.ij.transposed) H[t.ij.index] += H_ij.transpose();
      else H[t.ij.index] += H_ij;
    }
  }
  h_diagonal_.resize(g_.size());
  for (int f = 0; f < cholesky_.blocks(); ++f) h_diagonal_.segment<7>(7 * f) = H[diagonal_slot_[f]].diagonal();
  h_assembled_ = true;
}

bool PoseGraphSolver::gradientTest(const std::vector<Sim3>& x, bool* converged) const {
  if (!g_.allFinite()) return false;
  *converged = false;
  for (int f = 0; f < cholesky_.blocks(); ++f) {
    const Sim3& xf = x[free_vertex_[f]];
    Sim3 moved;
    if (!retract(xf, -g_.segment<7>(7 * f), &moved)) return false;
    // One vertex over the tolerance decides the test: the others need not be moved.
    if ((ambient(xf) - ambient(moved)).lpNorm<Eigen::Infinity>() > settings_.gradient_tolerance) return true;
  }
  *converged = true;
  return true;
}

bool PoseGraphSolver::computeStep(const Eigen::VectorXd& damping, Eigen::VectorXd* delta, double* model_decrease) {
  h_assembled_ = false;  // factorised in place
  if (!cholesky_.factorize(damping)) return false;
  *delta = -cholesky_.solve(g_);
  if (!delta->allFinite()) return false;
  // cost - model cost = -(g . delta + delta^T H delta / 2) with the undamped H, and the step solves
  // (H + D) delta = -g: delta^T H delta = -delta^T (g + D delta).
  *model_decrease = 0.5 * (delta->dot(damping.cwiseProduct(*delta)) - g_.dot(*delta));
  return *model_decrease > 0.0;
}

bool PoseGraphSolver::retractAll(const std::vector<Sim3>& x, const Eigen::VectorXd& delta,
                                 std::vector<Sim3>* out) const {
  for (int f = 0; f < cholesky_.blocks(); ++f) {
    const int v = free_vertex_[f];
    if (!retract(x[v], delta.segment<7>(7 * f), &(*out)[v])) return false;
  }
  return true;
}

double PoseGraphSolver::ambientNorm(const std::vector<Sim3>& x) const {
  double s = 0;
  for (int v : free_vertex_) s += ambient(x[v]).squaredNorm();
  return std::sqrt(s);
}

double PoseGraphSolver::ambientDistance(const std::vector<Sim3>& x, const std::vector<Sim3>& y) const {
  double s = 0;
  for (int v : free_vertex_) s += (ambient(x[v]) - ambient(y[v])).squaredNorm();
  return std::sqrt(s);
}

SolveSummary PoseGraphSolver::solve(std::vector<Sim3>* poses, const std::vector<double>& weight, int max_iterations,
                                    double function_tolerance) {
  SolveSummary summary;
  if (cholesky_.blocks() == 0) return summary;  // nothing to move
  const TrustRegionSettings& s = settings_;
  std::vector<Sim3>& x = x_;
  std::vector<Sim3>& candidate = candidate_;
  Evaluation& at_x = at_x_;
  Evaluation& at_candidate = at_candidate_;
  bool gradient_converged = false;
  if (!reuseLastSolve(*poses, weight, &gradient_converged)) {
    last_solve_valid_ = false;
    x = *poses;
    if (!evaluate(x, weight, &at_x) || !linearise(x, at_x, weight, &gradient_converged)) {
      summary.failed = true;
      return summary;
    }
  }
  last_solve_valid_ = false;  // until this solve has ended without failure
  candidate = x;
  // Jacobi scaling of the columns, fixed at the start of the solve (Ceres' jacobi_scaling). The
  // system is solved unscaled; the scaling shapes the LM diagonal through its clamp.
  const Eigen::Index n = g_.size();
  Eigen::VectorXd column_scale2(n), lm_diagonal(n), damping(n), delta;
  column_scale2 = (1.0 / (1.0 + h_diagonal_.array().sqrt())).square().matrix();
  double radius = s.initial_radius, decrease_factor = 2.0;
  double x_norm = -1.0;  // no parameter test before the first successful step, as in Ceres 2.1
  bool successful = true, new_diagonal = true;
  int invalid_steps = 0;
  while (summary.iterations < max_iterations && !(successful && gradient_converged) &&
         radius > s.min_radius) {
    if (new_diagonal) {
      lm_diagonal = (h_diagonal_.cwiseProduct(column_scale2)).cwiseMax(s.min_diagonal).cwiseMin(s.max_diagonal);
      new_diagonal = false;
    }
    damping = lm_diagonal.cwiseQuotient(column_scale2) / radius;
    if (!h_assembled_) assemble(x, at_x, weight);  // a factorisation after a refused step took it
    double model_decrease = 0;
    if (!computeStep(damping, &delta, &model_decrease)) {
      if (++invalid_steps >= s.max_consecutive_invalid_steps) {
        summary.failed = true;
        return summary;
      }
      radius /= decrease_factor;
      decrease_factor *= 2.0;
      successful = false;
      ++summary.iterations;
      continue;
    }
    invalid_steps = 0;
    const bool moved = retractAll(x, delta, &candidate);
    const double candidate_cost =
        moved && evaluate(candidate, weight, &at_candidate) ? at_candidate.cost : std::numeric_limits<double>::max();
    // Converged: the step or the cost change is negligible; the step is not taken.
    if (moved && x_norm >= 0.0 && ambientDistance(x, candidate) <= s.parameter_tolerance * (x_norm + s.parameter_tolerance))
      break;
    if (std::abs(at_x.cost - candidate_cost) <= function_tolerance * at_x.cost) break;
    const double relative_decrease = candidate_cost == std::numeric_limits<double>::max()
                                         ? std::numeric_limits<double>::lowest()
                                         : (at_x.cost - candidate_cost) / model_decrease;
    if (relative_decrease > s.min_relative_decrease) {
      if (!linearise(candidate, at_candidate, weight, &gradient_converged)) {
        summary.failed = true;
        return summary;
      }
      x.swap(candidate);
      std::swap(at_x, at_candidate);
      x_norm = ambientNorm(x);
      radius = std::min(s.max_radius, radius / std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * relative_decrease - 1.0, 3)));
      decrease_factor = 2.0;
      successful = true;
      new_diagonal = true;
    } else {
      radius /= decrease_factor;
      decrease_factor *= 2.0;
      successful = false;
    }
    ++summary.iterations;
  }
  *poses = x;
  last_solve_valid_ = true;
  last_weight_ = weight;
  gradient_converged_ = gradient_converged;
  return summary;
}

}  // namespace dsmloop
