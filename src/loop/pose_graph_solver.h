#pragma once
// The weighted least-squares solver of optimisePoseGraph (internal to the loop module): an own
// Levenberg-Marquardt on the 7-dof tangent of the vertices that follows Ceres' (the solver the pose
// graph used before), with analytic Jacobians, normal equations assembled in 7x7 blocks into a
// pattern fixed for the whole optimisation, and one BlockSparseCholesky whose ordering and symbolic
// analysis serve every factorisation of every solve (the GNC iterations only change weights).
#include <Eigen/Core>
#include <utility>
#include <vector>

#include "dsmloop/loop/block_sparse_cholesky.h"
#include "dsmloop/loop/pose_graph.h"

namespace dsmloop {

/// The trust-region settings of the Levenberg-Marquardt solves: Ceres' defaults (2.1), with which
/// this pose graph was solved before the own solver replaced Ceres. Keeping them keeps the steps,
/// the stopping points and so the GNC decisions that were tuned and measured with them; the
/// solver follows Ceres' LM (Jacobi scaling, radius updates, acceptance and stopping tests).
struct TrustRegionSettings {
  double initial_radius = 1e4;
  double max_radius = 1e16;
  double min_radius = 1e-32;            ///< converged when the radius falls to it
  double min_relative_decrease = 1e-3;  ///< a step is taken when actual / predicted decrease exceeds it
  double min_diagonal = 1e-6;           ///< clamp of the (Jacobi-scaled) LM diagonal
  double max_diagonal = 1e32;
  double gradient_tolerance = 1e-10;    ///< converged when max |x - x * exp(-gradient)| falls to it
  double parameter_tolerance = 1e-8;    ///< converged when |step| <= this * (|x| + this)
  int max_consecutive_invalid_steps = 5;  ///< failure after that many steps without a model decrease
};

/// The square roots L^T of the edges' informations (information = L L^T) and the chi2 they give,
/// |L^T e|^2. A diagonal information (as from standard deviations: the loop closer's and the
/// benchmark's) keeps only its diagonal: the same products without the zeros, so the same numbers,
/// at 7 values instead of 49 per edge.
class EdgeWhitening {
 public:
  explicit EdgeWhitening(const std::vector<PoseGraphEdge>& edges);
  double chi2(int edge, const Vec7& e) const {
    const int f = full_index_[edge];
    return f < 0 ? diagonal_[edge].cwiseProduct(e).squaredNorm() : (full_[f] * e).squaredNorm();
  }
  bool isDiagonal(int edge) const { return full_index_[edge] < 0; }

 private:
  std::vector<Vec7> diagonal_;   ///< per edge: the diagonal of L^T (when the information is diagonal)
  std::vector<int> full_index_;  ///< per edge: its L^T in full_, -1 when diagonal
  std::vector<Mat7> full_;
};

struct SolveSummary {
  int iterations = 0;  ///< LM iterations, unsuccessful steps included, the stopping one not
  bool failed = false;
};

/// Weighted least squares over the vertices: 0.5 * sum_k w_k |L_k^T e_k|^2 with the fixed vertices
/// and those without edges held constant, minimised by Levenberg-Marquardt from given poses.
/// Everything that depends only on the graph (which vertices are free, the block pattern, its
/// ordering and symbolic factorisation) is set up once by the constructor; the weights may change
/// between solves (GNC).
class PoseGraphSolver {
 public:
  PoseGraphSolver(const std::vector<PoseGraphEdge>& edges, const EdgeWhitening& whitening,
                  const std::vector<int>& fixed_vertices, int n_vertices);

  /// False for fixed vertices and for those without edges (which the solver never moves).
  bool isFree(int v) const { return free_index_[v] >= 0; }

  /// One solve of at most max_iterations LM iterations from *poses, edge k weighted by weight[k];
  /// stops early when the cost changes by less than function_tolerance (relative) or by the
  /// tolerances of TrustRegionSettings. On failure (a residual that cannot be evaluated at the
  /// start or at an accepted point, or repeated steps without a model decrease) *poses is left as
  /// it was.
  SolveSummary solve(std::vector<Sim3>* poses, const std::vector<double>& weight, int max_iterations,
                     double function_tolerance);

 private:
  struct Term {
    int edge;
    int fi, fj;                    ///< free indices of the edge's vertices (-1: constant)
    BlockSparseCholesky::Slot ij;  ///< where H_ij goes (both free)
    Sim3 S_j_i_measured;           ///< S_i_j^-1
  };
  /// The residuals at some poses and their cost. Kept from the evaluation of a candidate step so
  /// that, when the step is taken, the normal equations at it need not evaluate them again.
  struct Evaluation {
    std::vector<Sim3> inverse;   ///< S_world_v^-1 per vertex
    std::vector<Vec7> residual;  ///< per term
    std::vector<double> chi2;    ///< per term, |L^T e|^2
    double cost = 0;
  };

  static std::vector<int> freeIndices(const std::vector<PoseGraphEdge>& edges, const std::vector<int>& fixed_vertices,
                                      int n_vertices);
  static int freeCount(const std::vector<int>& free_index) {
    return static_cast<int>(std::count_if(free_index.begin(), free_index.end(), [](int f) { return f >= 0; }));
  }
  static std::vector<std::pair<int, int>> freePairs(const std::vector<PoseGraphEdge>& edges,
                                                    const std::vector<int>& free_index);

  /// The residuals and the cost at x; false when a residual cannot be evaluated (a vertex without
  /// a positive scale, or not finite) or the cost is not finite.
  bool evaluate(const std::vector<Sim3>& x, const std::vector<double>& weight, Evaluation* ev) const;
  /// ev->cost from its chi2 with other weights (the sum evaluate() forms, so bit-identical to it).
  bool reweigh(const std::vector<double>& weight, Evaluation* ev) const;
  /// The evaluation and, when the weights are also the same, the linearisation at the start of a
  /// solve from what the previous solve ended with, when it ended at these poses: successive
  /// GNC solves and the final solve start where the previous one stopped. False: compute them.
  bool reuseLastSolve(const std::vector<Sim3>& poses, const std::vector<double>& weight, bool* gradient_converged);
  /// assemble() and the gradient test's verdict; false when that test cannot be evaluated.
  bool linearise(const std::vector<Sim3>& x, const Evaluation& ev, const std::vector<double>& weight,
                 bool* gradient_converged);
  /// The gradient g_, the normal matrix H = J^T W J (into cholesky_.matrix()) and its diagonal
  /// h_diagonal_ at x, evaluated as ev.
  void assemble(const std::vector<Sim3>& x, const Evaluation& ev, const std::vector<double>& weight);
  /// Ceres' gradient test: converged when max |x - x * exp(-g)| over the free vertices (ambient
  /// coordinates) is at most gradient_tolerance. False (a failure, as in Ceres) when g is not
  /// finite or a retraction fails; the vertices after the first one over the tolerance are not
  /// moved, the verdict being known (so an overflow there goes unseen, where Ceres would fail).
  bool gradientTest(const std::vector<Sim3>& x, bool* converged) const;
  /// The step solving (H + diag(damping)) delta = -g and the decrease of the quadratic model it
  /// predicts; false (an invalid step) when the system is not positive definite, the step is not
  /// finite or the predicted decrease is not positive. H is factorised in place: a next step at the
  /// same point (after a refused one) assembles it again, which costs less than keeping a copy
  /// through every step (steps are rarely refused: none in pgo_bench).
  bool computeStep(const Eigen::VectorXd& damping, Eigen::VectorXd* delta, double* model_decrease);
  /// out = x with the free vertices moved by delta, false when a retraction fails.
  bool retractAll(const std::vector<Sim3>& x, const Eigen::VectorXd& delta, std::vector<Sim3>* out) const;
  double ambientNorm(const std::vector<Sim3>& x) const;
  double ambientDistance(const std::vector<Sim3>& x, const std::vector<Sim3>& y) const;

  const std::vector<PoseGraphEdge>& edges_;
  const EdgeWhitening& whitening_;
  std::vector<int> free_index_;   ///< per vertex: its index among the free vertices, or -1
  std::vector<int> free_vertex_;  ///< per free index: the vertex
  BlockSparseCholesky cholesky_;
  std::vector<int> diagonal_slot_;  ///< per free index: where its diagonal block of H goes
  std::vector<Term> terms_;         ///< the edges touching a free vertex
  Eigen::VectorXd g_;               ///< gradient J^T W r
  Eigen::VectorXd h_diagonal_;      ///< diagonal of H
  bool h_assembled_ = false;        ///< cholesky_.matrix() holds H (not yet factorised)
  TrustRegionSettings settings_;
  // Work space of solve(), kept across the solves of one optimisation (they are many under GNC).
  // After a solve that did not fail, x_ holds the poses it returned, at_x_ their evaluation, and
  // g_, h_diagonal_, gradient_converged_ (and H while h_assembled_) their linearisation with the
  // weights last_weight_.
  std::vector<Sim3> x_, candidate_;
  Evaluation at_x_, at_candidate_;
  bool last_solve_valid_ = false;
  std::vector<double> last_weight_;
  bool gradient_converged_ = false;
};

}  // namespace dsmloop
