// Sim(3) pose graph: drift correction by a true loop, rejection of false loops (GNC-TLS), the
// rollback rule, fixed vertices, input validation and the analytic residual Jacobian.
#include "dsmloop/loop/pose_graph.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

namespace dsmloop {
namespace {

Mat7 diagInformation(double sigma_t, double sigma_r, double sigma_s) {
  Vec7 d;
  d << Vec3::Constant(1.0 / (sigma_t * sigma_t)), Vec3::Constant(1.0 / (sigma_r * sigma_r)), 1.0 / (sigma_s * sigma_s);
  return d.asDiagonal();
}

Vec7 randomTangent(std::mt19937& rng, double t, double r, double s) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec7 x;
  for (int k = 0; k < 3; ++k) x[k] = t * n(rng);
  for (int k = 3; k < 6; ++k) x[k] = r * n(rng);
  x[6] = s * n(rng);
  return x;
}

/// A circle of n poses (radius 10 m, looking along the tangent, gently bobbing), odometry with a
/// constant scale and yaw drift per step plus noise, covisibility edges to the next 2 and 3
/// vertices computed from the drifted poses (as a tracker would make them). Vertex 0 is exact.
struct DriftGraph {
  std::vector<Sim3> gt, drifted;
  std::vector<PoseGraphEdge> edges;
  Mat7 info;
  int n = 0;

  explicit DriftGraph(int n_poses, unsigned seed = 1) : n(n_poses) {
    std::mt19937 rng(seed);
    // The drift per step is a third of the odometry's standard deviation, so that the drift over
    // the loop (0.6 rad, x1.8) is consistent with the informations the graph states.
    const double sigma_t = 0.02, sigma_r = 0.01, sigma_s = 0.01;
    info = diagInformation(sigma_t, sigma_r, sigma_s);
    for (int k = 0; k < n; ++k) {
      const double a = 2.0 * M_PI * k / n;
      const Quat q = so3Exp(Vec3(0.05 * std::sin(3 * a), 0.0, a));
      gt.emplace_back(q, Vec3(10.0 * std::cos(a), 10.0 * std::sin(a), 0.3 * std::sin(2 * a)), 1.0);
    }
    Vec7 bias = Vec7::Zero();
    bias[5] = 0.003;  // yaw drift per step (0.6 rad over 200 steps)
    bias[6] = 0.003;  // scale drift per step (x1.8 over 200 steps)
    drifted.push_back(gt[0]);
    for (int k = 0; k + 1 < n; ++k) {
      const Sim3 rel = gt[k].inverse() * gt[k + 1] * Sim3::exp(bias + randomTangent(rng, 0.3 * sigma_t, 0.3 * sigma_r, 0.3 * sigma_s));
      drifted.push_back(drifted.back() * rel);
      edges.push_back({k, k + 1, rel, info, PoseGraphEdgeKind::Odometry});
    }
    for (int k = 0; k < n; ++k) {
      for (int d : {2, 3}) {
        if (k + d >= n) continue;
        edges.push_back({k, k + d, drifted[k].inverse() * drifted[k + d], info / d, PoseGraphEdgeKind::Covisibility});
      }
    }
  }
  PoseGraphEdge trueLoop(int i, int j) const {
    return {i, j, gt[i].inverse() * gt[j], info, PoseGraphEdgeKind::Loop};
  }
};

double ape(const std::vector<Sim3>& est, const std::vector<Sim3>& gt) {
  double s = 0;
  for (size_t k = 0; k < est.size(); ++k) s += (est[k].translation() - gt[k].translation()).squaredNorm();
  return std::sqrt(s / static_cast<double>(est.size()));
}

double maxDeviation(const std::vector<Sim3>& a, const std::vector<Sim3>& b) {
  double m = 0;
  for (size_t k = 0; k < a.size(); ++k) m = std::max(m, (a[k].inverse() * b[k]).log().norm());
  return m;
}

TEST(PoseGraph, TrueLoopRemovesDrift) {
  DriftGraph g(200);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(199, 0));
  const double before = ape(g.drifted, g.gt);
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0});
  const double after = ape(r.S_world_cam, g.gt);
  EXPECT_FALSE(r.rolled_back) << r.reason;
  EXPECT_TRUE(r.loop_inlier[edges.size() - 1]);
  EXPECT_GT(before, 3.0);  // the drift is real: metres
  EXPECT_LT(after, before / 10.0) << "before " << before << " after " << after;
  EXPECT_LT(r.odometry_mean_chi2, 14.0);
  std::printf("APE before %.3f m, after %.4f m, GNC iterations %d, LM iterations %d, %.1f ms\n", before, after,
              r.gnc_iterations, r.solver_iterations, r.time_ms);
}

TEST(PoseGraph, FalseLoopsAreRejected) {
  DriftGraph g(200);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(199, 0));
  const PoseGraphResult clean = optimisePoseGraph(g.drifted, edges, {0});
  const size_t true_index = edges.size() - 1;
  std::mt19937 rng(7);
  std::uniform_int_distribution<int> vertex(0, g.n - 1);
  int added = 0;
  while (added < 5) {
    const int i = vertex(rng), j = vertex(rng);
    const int gap = std::abs(i - j);
    if (std::min(gap, g.n - gap) < 40) continue;  // far apart on the circle
    // A plausible-looking but wrong measurement: "the same place", slightly turned.
    const Sim3 wrong = Sim3::exp(randomTangent(rng, 0.5, 0.2, 0.05));
    edges.push_back({i, j, wrong, g.info, PoseGraphEdgeKind::Loop});
    ++added;
  }
  // The defaults, and each of the two safeguards alone: normalised GNC weights without the
  // recovery step, plain GNC (which drops all six here) with the recovery step.
  PoseGraphOptions gnc_only, recovery_only;
  gnc_only.recovery_attempts = 0;
  recovery_only.gnc_normalise_weights = false;
  for (const PoseGraphOptions& o : {PoseGraphOptions{}, gnc_only, recovery_only}) {
    const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0}, o);
    EXPECT_FALSE(r.rolled_back) << r.reason;
    EXPECT_TRUE(r.loop_inlier[true_index]);
    for (size_t k = true_index + 1; k < edges.size(); ++k) EXPECT_FALSE(r.loop_inlier[k]) << "false loop " << k;
    EXPECT_EQ(r.accepted_loops, 1);
    EXPECT_EQ(r.rejected_loops, 5);
    const double a_clean = ape(clean.S_world_cam, g.gt), a = ape(r.S_world_cam, g.gt);
    EXPECT_LT(a, a_clean * 1.05 + 1e-3) << "with false loops " << a << " true loop alone " << a_clean;
    std::printf("APE true loop alone %.4f m, with 5 false loops %.4f m, GNC iterations %d, LM iterations %d, "
                "recovery solves %d, %.1f ms\n",
                a_clean, a, r.gnc_iterations, r.solver_iterations, r.recovery_solves, r.time_ms);
  }
}

TEST(PoseGraph, SingleInconsistentLoopIsRejectedOrRolledBack) {
  DriftGraph g(200);
  std::vector<PoseGraphEdge> edges = g.edges;
  // Claims vertex 150 sits where vertex 50 is (they are 20 m apart).
  edges.push_back({50, 150, Sim3::exp(Vec7::Constant(0.01)), g.info, PoseGraphEdgeKind::Loop});
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0});
  EXPECT_TRUE(!r.loop_inlier.back() || r.rolled_back);
  EXPECT_LT(maxDeviation(r.S_world_cam, g.drifted), 1e-3);

  // Without the default rollback-without-loops the odometry graph is re-optimised: it stays put.
  PoseGraphOptions keep;
  keep.rollback_without_loops = false;
  const PoseGraphResult k = optimisePoseGraph(g.drifted, edges, {0}, keep);
  EXPECT_FALSE(k.loop_inlier.back());
  EXPECT_LT(maxDeviation(k.S_world_cam, g.drifted), 0.05);
}

TEST(PoseGraph, RollbackRuleCatchesAnAcceptedFalseLoop) {
  DriftGraph g(200);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back({50, 150, Sim3::exp(Vec7::Constant(0.01)), g.info, PoseGraphEdgeKind::Loop});
  PoseGraphOptions o;  // GNC and the loop gate switched off: the false loop is accepted ...
  o.tls_chi2 = 1e12;
  o.loop_chi2_max = 1e12;
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0}, o);
  EXPECT_TRUE(r.loop_inlier.back());
  EXPECT_TRUE(r.rolled_back);  // ... and bends the circle: the odometry edges object
  EXPECT_FALSE(r.reason.empty());
  EXPECT_TRUE(r.odometry_mean_chi2 > o.odometry_max_mean_chi2 ||
              r.odometry_broken > o.odometry_max_broken_fraction * static_cast<double>(g.edges.size()))
      << r.odometry_mean_chi2 << " " << r.odometry_broken;
  std::printf("rolled back: %s\n", r.reason.c_str());
  EXPECT_LT(maxDeviation(r.S_world_cam, g.drifted), 1e-12);  // the input poses
}

TEST(PoseGraph, FixedVerticesDoNotMove) {
  DriftGraph g(120);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(119, 0));
  const std::vector<int> fixed = {0, 1, 2};  // the drifted start is still on the ground truth
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, fixed);
  ASSERT_FALSE(r.rolled_back) << r.reason;
  for (int f : fixed) {
    EXPECT_EQ(r.S_world_cam[f].quat().coeffs(), g.drifted[f].quat().coeffs());
    EXPECT_EQ(r.S_world_cam[f].translation(), g.drifted[f].translation());
    EXPECT_EQ(r.S_world_cam[f].scale(), g.drifted[f].scale());
  }
  EXPECT_GT(maxDeviation(r.S_world_cam, g.drifted), 0.01);  // the others did move
}

TEST(PoseGraph, ConsistentGraphIsUnchanged) {
  DriftGraph g(50);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back({49, 0, g.drifted[49].inverse() * g.drifted[0], g.info, PoseGraphEdgeKind::Loop});
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0});
  EXPECT_FALSE(r.rolled_back) << r.reason;
  EXPECT_TRUE(r.loop_inlier.back());
  EXPECT_LT(maxDeviation(r.S_world_cam, g.drifted), 1e-6);
  EXPECT_EQ(r.gnc_iterations, 0);
}

TEST(PoseGraph, InvalidInputThrows) {
  DriftGraph g(10);
  const std::vector<Sim3>& v = g.drifted;
  EXPECT_THROW(optimisePoseGraph(v, g.edges, {}), std::invalid_argument);    // no gauge
  EXPECT_THROW(optimisePoseGraph(v, g.edges, {10}), std::invalid_argument);  // missing fixed vertex
  auto bad_edge = g.edges;
  bad_edge[0].j = 10;
  EXPECT_THROW(optimisePoseGraph(v, bad_edge, {0}), std::invalid_argument);
  bad_edge[0].j = -1;
  EXPECT_THROW(optimisePoseGraph(v, bad_edge, {0}), std::invalid_argument);
  bad_edge[0].j = bad_edge[0].i;
  EXPECT_THROW(optimisePoseGraph(v, bad_edge, {0}), std::invalid_argument);
  auto bad_info = g.edges;
  bad_info[1].information(2, 2) = -1.0;
  EXPECT_THROW(optimisePoseGraph(v, bad_info, {0}), std::invalid_argument);
  auto bad_meas = g.edges;
  bad_meas[2].S_i_j.translation().x() = NAN;
  EXPECT_THROW(optimisePoseGraph(v, bad_meas, {0}), std::invalid_argument);
  auto bad_pose = v;
  bad_pose[3].translation().y() = INFINITY;
  EXPECT_THROW(optimisePoseGraph(bad_pose, g.edges, {0}), std::invalid_argument);
  bad_pose = v;
  bad_pose[4].setScale(0.0);
  EXPECT_THROW(optimisePoseGraph(bad_pose, g.edges, {0}), std::invalid_argument);
  try {
    optimisePoseGraph(v, bad_edge, {0});
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("edge 0"), std::string::npos) << e.what();
  }
  PoseGraphOptions o;
  o.gnc_mu_factor = 1.0;
  EXPECT_THROW(optimisePoseGraph(v, g.edges, {0}, o), InputError);
}

TEST(PoseGraph, ResidualJacobianMatchesNumeric) {
  std::mt19937 rng(3);
  // Up to |e| of about 2 (a rotation error of ~1 rad) the series of Jr^-1 is exact to 1e-6; beyond
  // it is a good direction only (checked loosely: such edges are false loops GNC drops).
  for (double size : {1e-3, 0.1, 0.4, 1.5}) {
    const double tol = size > 1.0 ? 1e-3 : 1e-6;
    for (int trial = 0; trial < 5; ++trial) {
      const Sim3 Si = Sim3::exp(randomTangent(rng, 2.0, 1.0, 0.5));
      const Sim3 Sj = Sim3::exp(randomTangent(rng, 2.0, 1.0, 0.5));
      // A measurement off the truth by `size`, so the residual has about that magnitude.
      const Sim3 S_i_j = Si.inverse() * Sj * Sim3::exp(randomTangent(rng, size, size, size));
      Mat7 Ji, Jj;
      const Vec7 e = poseGraphResidual(Si, Sj, S_i_j, &Ji, &Jj);
      Mat7 Ni, Nj;
      const double h = 1e-6;
      for (int c = 0; c < 7; ++c) {
        const Vec7 d = h * Vec7::Unit(c);
        Ni.col(c) = (poseGraphResidual(Si * Sim3::exp(d), Sj, S_i_j) - poseGraphResidual(Si * Sim3::exp(-d), Sj, S_i_j)) / (2 * h);
        Nj.col(c) = (poseGraphResidual(Si, Sj * Sim3::exp(d), S_i_j) - poseGraphResidual(Si, Sj * Sim3::exp(-d), S_i_j)) / (2 * h);
      }
      const double scale = 1.0 + Ni.norm();
      EXPECT_LT((Ji - Ni).norm() / scale, tol) << "|e| " << e.norm() << "\n" << Ji << "\n\n" << Ni;
      EXPECT_LT((Jj - Nj).norm() / (1.0 + Nj.norm()), tol) << "|e| " << e.norm() << "\n" << Jj << "\n\n" << Nj;
    }
  }
}

TEST(PoseGraph, IsDeterministic) {
  // Same input, bit-identical output, through GNC (false loops) and the recovery and final solves.
  DriftGraph g(120);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(119, 0));
  edges.push_back({30, 90, Sim3::exp(Vec7::Constant(0.02)), g.info, PoseGraphEdgeKind::Loop});
  edges.push_back({10, 70, Sim3::exp(Vec7::Constant(-0.01)), g.info, PoseGraphEdgeKind::Loop});
  const PoseGraphResult a = optimisePoseGraph(g.drifted, edges, {0});
  const PoseGraphResult b = optimisePoseGraph(g.drifted, edges, {0});
  EXPECT_GT(a.gnc_iterations, 0);
  EXPECT_EQ(a.solver_iterations, b.solver_iterations);
  EXPECT_EQ(a.gnc_iterations, b.gnc_iterations);
  EXPECT_EQ(a.loop_inlier, b.loop_inlier);
  EXPECT_EQ(a.chi2, b.chi2);
  EXPECT_EQ(a.loop_weight, b.loop_weight);
  ASSERT_EQ(a.S_world_cam.size(), b.S_world_cam.size());
  for (size_t v = 0; v < a.S_world_cam.size(); ++v) {
    EXPECT_EQ(a.S_world_cam[v].quat().coeffs(), b.S_world_cam[v].quat().coeffs());
    EXPECT_EQ(a.S_world_cam[v].translation(), b.S_world_cam[v].translation());
    EXPECT_EQ(a.S_world_cam[v].scale(), b.S_world_cam[v].scale());
  }
}

TEST(PoseGraph, VertexHeldOnlyByRejectedLoops) {
  // Vertex 100 has no edge but two loops that contradict each other (they put it next to vertex
  // 50 and next to vertex 20, 16 m apart). With both rejected (weight 0) its block of the normal
  // equations is zero, and only the Levenberg-Marquardt damping keeps the system solvable.
  DriftGraph g(100);
  std::vector<Sim3> poses = g.drifted;
  poses.push_back(g.drifted[35]);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(99, 0));
  edges.push_back({50, 100, Sim3::exp(Vec7::Constant(0.01)), g.info, PoseGraphEdgeKind::Loop});
  edges.push_back({20, 100, Sim3::exp(Vec7::Constant(-0.01)), g.info, PoseGraphEdgeKind::Loop});
  PoseGraphOptions o;
  o.recovery_attempts = 0;  // would try each of the two alone
  o.readmit_loops = false;
  const PoseGraphResult r = optimisePoseGraph(poses, edges, {0}, o);
  ASSERT_FALSE(r.rolled_back) << r.reason;
  EXPECT_TRUE(r.loop_inlier[edges.size() - 3]);
  EXPECT_FALSE(r.loop_inlier[edges.size() - 2]);
  EXPECT_FALSE(r.loop_inlier[edges.size() - 1]);
  EXPECT_TRUE(r.S_world_cam[100].isFinite());
  const std::vector<Sim3> ring(r.S_world_cam.begin(), r.S_world_cam.begin() + 100);
  EXPECT_LT(ape(ring, g.gt), ape(g.drifted, g.gt) / 5);
}

TEST(PoseGraph, EveryVertexFixed) {
  DriftGraph g(20);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(19, 0));
  std::vector<int> all(20);
  for (int v = 0; v < 20; ++v) all[v] = v;
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, all);
  EXPECT_EQ(r.solver_iterations, 0);
  for (int v = 0; v < 20; ++v) EXPECT_EQ(r.S_world_cam[v].translation(), g.drifted[v].translation());
}

TEST(PoseGraph, FullInformationsAreUsedWhole) {
  // Informations with off-diagonal terms (translation-rotation coupling): the drift is still
  // removed, and the reported chi2 are e^T * information * e of the returned poses.
  DriftGraph g(200);
  std::vector<PoseGraphEdge> edges = g.edges;
  edges.push_back(g.trueLoop(199, 0));
  for (PoseGraphEdge& e : edges) {
    for (int k = 0; k < 3; ++k) {
      const double c = 0.3 * std::sqrt(e.information(k, k) * e.information(k + 3, k + 3));
      e.information(k, k + 3) = e.information(k + 3, k) = c;
    }
  }
  const PoseGraphResult r = optimisePoseGraph(g.drifted, edges, {0});
  ASSERT_FALSE(r.rolled_back) << r.reason;
  EXPECT_TRUE(r.loop_inlier.back());
  EXPECT_LT(ape(r.S_world_cam, g.gt), ape(g.drifted, g.gt) / 10.0);
  for (size_t k = 0; k < edges.size(); ++k) {
    const Vec7 e = poseGraphResidual(r.S_world_cam[edges[k].i], r.S_world_cam[edges[k].j], edges[k].S_i_j);
    const double chi2 = e.dot(edges[k].information * e);
    EXPECT_NEAR(r.chi2[k], chi2, 1e-9 * (1.0 + chi2));
  }
}

}  // namespace
}  // namespace dsmloop
