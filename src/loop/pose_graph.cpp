// Sim(3) pose graph with GNC-TLS loop edges: input checks, the GNC schedule over the loop edges,
// recovery, re-admission and the rollback rule. The least-squares solves are PoseGraphSolver's
// (pose_graph_solver.h); docs/loop.md has the details and figures.
#include "dsmloop/loop/pose_graph.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "dsmloop/util/timer.h"
#include "pose_graph_solver.h"

namespace dsmloop {

namespace {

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

PoseGraphResult optimisePoseGraph(const std::vector<Sim3>& S_world_cam, const std::vector<PoseGraphEdge>& edges,
                                  const std::vector<int>& fixed_vertices, const PoseGraphOptions& options) {
  const Timer timer;
  options.check();
  validate(S_world_cam, edges, fixed_vertices);
  const int n_vertices = static_cast<int>(S_world_cam.size());
  const int n_edges = static_cast<int>(edges.size());

  std::vector<Sim3> poses = S_world_cam;
  std::vector<double> weight(n_edges, 1.0);
  std::vector<int> loops;
  for (int k = 0; k < n_edges; ++k) {
    if (edges[k].kind == PoseGraphEdgeKind::Loop) loops.push_back(k);
  }
  const EdgeWhitening whitening(edges);

  PoseGraphSolver solver(edges, whitening, fixed_vertices, n_vertices);

  PoseGraphResult result;
  auto chi2Of = [&](int k, const std::vector<Sim3>& p) {
    const PoseGraphEdge& e = edges[k];
    return whitening.chi2(k, poseGraphResidual(p[e.i], p[e.j], e.S_i_j));
  };
  bool solver_ok = true;
  auto solve = [&](int iterations) {
    const SolveSummary s = solver.solve(&poses, weight, iterations, options.function_tolerance);
    result.solver_iterations += s.iterations;
    if (s.failed) solver_ok = false;
  };

  // The rollback rule (see PoseGraphOptions): the odometry / covisibility edges that break, and
  // their mean chi2, from the chi2 of every edge at some poses.
  int n_known = 0;
  for (const PoseGraphEdge& e : edges) n_known += e.kind == PoseGraphEdgeKind::Loop ? 0 : 1;
  auto allChi2 = [&](const std::vector<Sim3>& p) {
    std::vector<double> c(n_edges);
    for (int k = 0; k < n_edges; ++k) c[k] = chi2Of(k, p);
    return c;
  };
  const std::vector<double> input_chi2 = allChi2(S_world_cam);
  auto odometryStats = [&](const std::vector<double>& chi2, int* broken) {
    double sum = 0;
    *broken = 0;
    for (int k = 0; k < n_edges; ++k) {
      if (edges[k].kind == PoseGraphEdgeKind::Loop) continue;
      sum += chi2[k];
      if (chi2[k] > options.odometry_chi2_max && chi2[k] > input_chi2[k]) ++*broken;
    }
    return n_known ? sum / n_known : 0.0;
  };
  auto odometryConsistent = [&](const std::vector<Sim3>& p) {
    int broken = 0;
    const double mean = odometryStats(allChi2(p), &broken);
    return broken <= options.odometry_max_broken_fraction * n_known && mean <= options.odometry_max_mean_chi2;
  };

  // ---- GNC-TLS over the loop edges (odometry and covisibility edges are known inliers).
  const double barc2 = options.tls_chi2;
  solve(options.initial_solver_iterations);
  std::vector<double> r2(loops.size());
  auto loopResiduals = [&] {
    for (size_t l = 0; l < loops.size(); ++l) r2[l] = chi2Of(loops[l], poses);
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
    const std::vector<Sim3> gnc_poses = poses;
    for (int attempt = 0; attempt < options.recovery_attempts && attempt < static_cast<int>(order.size()); ++attempt) {
      const int k = loops[order[attempt]];
      for (int kk : loops) weight[kk] = kk == k ? 1.0 : 0.0;
      poses = S_world_cam;
      solve(options.final_solver_iterations);
      ++result.recovery_solves;
      if (solver_ok && chi2Of(k, poses) <= options.loop_chi2_max && odometryConsistent(poses)) {
        recovered = k;
        break;
      }
      solver_ok = true;
    }
    if (recovered < 0) {
      for (int kk : loops) weight[kk] = 0.0;
      poses = gnc_poses;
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
      const double c = chi2Of(k, poses);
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
    if (result.loop_inlier[k] && chi2Of(k, poses) > options.loop_chi2_max) result.loop_inlier[k] = false;
  }
  for (int k : loops) (result.loop_inlier[k] ? result.accepted_loops : result.rejected_loops) += 1;

  // ---- Rollback rule on the odometry / covisibility edges.
  result.chi2 = allChi2(poses);
  result.odometry_mean_chi2 = odometryStats(result.chi2, &result.odometry_broken);

  bool finite = solver_ok;
  for (const Sim3& S : poses) finite = finite && S.isFinite();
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
    // Fixed and unconnected vertices come back bit-identical.
    for (int v = 0; v < n_vertices; ++v) result.S_world_cam[v] = solver.isFree(v) ? poses[v] : S_world_cam[v];
  }
  result.time_ms = timer.elapsedMs();
  return result;
}

}  // namespace dsmloop
