#pragma once
// Sim(3) pose-graph optimisation over all keyframes (issue 17), robust against false loops.
//
// Vertices are S_world_cam (one per keyframe). An edge measures the similarity between two
// vertices, S_i_j = S_world_i^-1 * S_world_j, and its residual is the 7-vector
//   e = log(S_i_j^-1 * S_world_i^-1 * S_world_j)      tangent [rho, omega, sigma]
// weighted by the square root of its information, so chi2 = e^T * information * e.
// Odometry and covisibility edges are plain least squares; loop edges are robust: Graduated
// Non-Convexity on a truncated least squares cost (Yang, Antonante, Tzoumas, Carlone, "Graduated
// Non-Convexity for Robust Spatial Perception", RA-L 2020; the scheme Kimera-RPGO uses). A loop
// edge whose GNC weight ends at 0, or whose chi2 after the optimisation exceeds
// loop_chi2_max, is rejected. A correction that leaves the odometry / covisibility edges
// inconsistent is rolled back (the input poses are returned). Details and figures: docs/loop.md.
//
// The least-squares solves are an own Levenberg-Marquardt (src/loop/pose_graph_solver.cpp) that
// follows Ceres' trust-region rules, over a block sparse Cholesky factorised in 7x7 blocks; this
// header is light.
#include <string>
#include <vector>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

enum class PoseGraphEdgeKind { Odometry, Covisibility, Loop };

struct PoseGraphEdge {
  int i = 0, j = 0;  ///< vertex indices
  Sim3 S_i_j;        ///< measured relative similarity: x_i = S_i_j * x_j  (S_world_i^-1 * S_world_j)
  /// Information in the tangent of the residual log(S_i_j^-1 * S_world_i^-1 * S_world_j)
  /// (symmetric positive definite).
  Mat7 information = Mat7::Identity();
  PoseGraphEdgeKind kind = PoseGraphEdgeKind::Covisibility;
};

/// Quantiles of the chi-square distribution with 7 degrees of freedom (one Sim3 edge).
inline constexpr double kChi2Dof7P95 = 14.067;
inline constexpr double kChi2Dof7P99 = 18.475;
inline constexpr double kChi2Dof7P999 = 24.322;

struct PoseGraphOptions {
  // ---- GNC on the truncated least squares cost of the loop edges.
  /// TLS truncation (barc^2, in chi2 units): a loop edge costs min(chi2, barc^2). The 99 %
  /// quantile of chi2(7): a correct loop edge with a correct information lies below it 99 times in
  /// 100, and a false loop between distant places lies orders of magnitude above it.
  double tls_chi2 = kChi2Dof7P99;
  /// mu is multiplied by this after every GNC iteration. 1.4 is the value of Yang et al. and of
  /// GTSAM's GncOptimizer; larger values need fewer iterations but risk locking in a wrong set.
  double gnc_mu_factor = 1.4;
  /// Upper bound on GNC iterations (each one a weighted least-squares solve). GNC stops earlier
  /// when every loop weight is 0 or 1 and unchanged, which takes about 15-20 iterations with the
  /// factor above (mu grows from about 1e-3 to about 1).
  int gnc_max_iterations = 40;
  /// Divide the loop weights by their maximum before each GNC solve (a deviation from Yang et al.).
  /// The odometry and covisibility edges are known inliers at weight 1, and the TLS weights early
  /// in GNC are about barc / r * sqrt(mu), far below 1 for every loop when false loops contort the
  /// first solution; the odometry then overrules every loop, true ones included, and their
  /// residuals grow back to the full drift. Normalised, the most consistent loop keeps full
  /// strength and the others are scaled relative to it. Once the weights are binary it changes
  /// nothing, so GNC still ends at a TLS solution. Measured (pgo_bench, 1000 keyframes, 18 true and
  /// 5 false loops): 18 true kept instead of 9, APE 0.97 m instead of 3.71 m.
  bool gnc_normalise_weights = true;
  /// When GNC keeps no loop edge, up to this many of them are tried alone (one solve each, the
  /// smallest chi2 in the all-loops solution first) and the first that passes loop_chi2_max and the
  /// rollback rule is kept. GNC-TLS with known-inlier odometry gives up a true loop whose drift is
  /// large when false loops contort the first solution (see pose_graph.cpp); 3 bounds the cost.
  int recovery_attempts = 3;
  /// After GNC, re-admit rejected loop edges whose chi2 at the solution with the accepted ones is
  /// below tls_chi2 (inliers by the TLS definition itself), one extra solve when any is.
  bool readmit_loops = true;

  // ---- Inner Levenberg-Marquardt solves (sparse normal equations, block Cholesky).
  /// The first solve, with every loop weight at 1, from the input poses (big corrections).
  int initial_solver_iterations = 30;
  /// Each GNC iteration: warm-started, the weights change little between iterations, so a few
  /// LM iterations suffice (the GNC weights are recomputed from their result anyway).
  int gnc_solver_iterations = 5;
  /// The final solve with the accepted loop edges at weight 1 and the rejected ones removed.
  int final_solver_iterations = 30;
  /// Relative cost change under which an LM solve stops (|change| <= this * cost; the rule and
  /// value of Ceres' function_tolerance, with which the pose graph was solved before).
  double function_tolerance = 1e-7;

  // ---- Verification after the optimisation.
  /// An accepted loop edge with chi2 above this after the final solve is rejected (and the final
  /// solve repeated once without it). The 99.9 % quantile of chi2(7): a margin over tls_chi2 for
  /// the shift of the final, unweighted solve, but still far below a false loop's chi2.
  double loop_chi2_max = kChi2Dof7P999;
  /// Rollback rule, on the odometry and covisibility edges: an edge "breaks" when its chi2 after
  /// the optimisation exceeds odometry_chi2_max (99.9 % quantile of chi2(7)) and grew beyond its
  /// chi2 at the input poses. With correct informations about 0.1 % of the edges exceed the
  /// quantile by chance; a loop that bends the map concentrates its error in the edges near
  /// the bend. The correction is rolled back when more than odometry_max_broken_fraction of
  /// these edges break ...
  double odometry_chi2_max = kChi2Dof7P999;
  double odometry_max_broken_fraction = 0.02;
  /// ... or when their mean chi2 exceeds this (a false loop spread thinly over a long chain
  /// breaks no single edge but raises all of them). The mean of chi2(7) is 7; twice that allows
  /// informations that are optimistic by a factor of two.
  double odometry_max_mean_chi2 = 2.0 * 7.0;
  /// Without any accepted loop edge there is no correction to apply: return the input poses
  /// (rolled_back = true) instead of a re-optimised odometry graph, which would only redistribute
  /// errors the local bundle adjustment has already settled.
  bool rollback_without_loops = true;

  template <class V>
  void visit(V& v) {
    v("tls_chi2", tls_chi2); v("gnc_mu_factor", gnc_mu_factor); v("gnc_max_iterations", gnc_max_iterations);
    v("gnc_normalise_weights", gnc_normalise_weights);
    v("recovery_attempts", recovery_attempts); v("readmit_loops", readmit_loops);
    v("initial_solver_iterations", initial_solver_iterations);
    v("gnc_solver_iterations", gnc_solver_iterations);
    v("final_solver_iterations", final_solver_iterations);
    v("function_tolerance", function_tolerance);
    v("loop_chi2_max", loop_chi2_max); v("odometry_chi2_max", odometry_chi2_max);
    v("odometry_max_broken_fraction", odometry_max_broken_fraction);
    v("odometry_max_mean_chi2", odometry_max_mean_chi2);
    v("rollback_without_loops", rollback_without_loops);
  }
  void check() const {
    requireOption(tls_chi2 > 0, "pose_graph.tls_chi2", "must be > 0");
    requireOption(gnc_mu_factor > 1.0, "pose_graph.gnc_mu_factor", "must be > 1");
    requireOption(gnc_max_iterations >= 1, "pose_graph.gnc_max_iterations", "must be >= 1");
    requireOption(recovery_attempts >= 0, "pose_graph.recovery_attempts", "must be >= 0");
    requireOption(initial_solver_iterations >= 1, "pose_graph.initial_solver_iterations", "must be >= 1");
    requireOption(gnc_solver_iterations >= 1, "pose_graph.gnc_solver_iterations", "must be >= 1");
    requireOption(final_solver_iterations >= 1, "pose_graph.final_solver_iterations", "must be >= 1");
    requireOption(function_tolerance > 0 && function_tolerance < 1, "pose_graph.function_tolerance", "must be in (0, 1)");
    requireOption(loop_chi2_max > 0, "pose_graph.loop_chi2_max", "must be > 0");
    requireOption(odometry_chi2_max > 0, "pose_graph.odometry_chi2_max", "must be > 0");
    requireOption(odometry_max_broken_fraction >= 0 && odometry_max_broken_fraction <= 1,
                  "pose_graph.odometry_max_broken_fraction", "must be in [0, 1]");
    requireOption(odometry_max_mean_chi2 > 0, "pose_graph.odometry_max_mean_chi2", "must be > 0");
  }
};

struct PoseGraphResult {
  std::vector<Sim3> S_world_cam;  ///< optimised vertices (the input ones when rolled back)
  std::vector<bool> loop_inlier;  ///< per edge (true for non-loop edges); false: rejected loop edge
  std::vector<double> chi2;       ///< per edge, at the returned poses
  std::vector<double> loop_weight;  ///< per edge: the final GNC weight (1 for non-loop edges)
  bool rolled_back = false;
  std::string reason;  ///< why the correction was not applied (empty when it was)
  int gnc_iterations = 0;
  int solver_iterations = 0;  ///< LM iterations over all solves
  int recovery_solves = 0;    ///< solves of the recovery step (see recovery_attempts)
  int accepted_loops = 0, rejected_loops = 0;
  double odometry_mean_chi2 = 0;  ///< mean chi2 of the non-loop edges after the optimisation
  int odometry_broken = 0;        ///< non-loop edges counted as broken by the rollback rule
  double time_ms = 0;
};

/// Optimises the vertices; fixed_vertices (at least one: the gauge) are held constant.
/// Throws std::invalid_argument on bad input (an edge to a missing vertex or from a vertex to
/// itself, non-finite poses or measurements, a non-positive scale, an information that is not
/// symmetric positive definite, no or a missing fixed vertex) and InputError on bad options.
PoseGraphResult optimisePoseGraph(const std::vector<Sim3>& S_world_cam, const std::vector<PoseGraphEdge>& edges,
                                  const std::vector<int>& fixed_vertices, const PoseGraphOptions& options = {});

/// The residual of one edge and its Jacobians with respect to right perturbations of the two
/// vertices (S_world_i * exp(d_i), S_world_j * exp(d_j)), unweighted. Exposed for the tests.
Vec7 poseGraphResidual(const Sim3& S_world_i, const Sim3& S_world_j, const Sim3& S_i_j, Mat7* J_i = nullptr,
                       Mat7* J_j = nullptr);

}  // namespace dsmloop
