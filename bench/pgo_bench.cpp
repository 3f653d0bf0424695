// Sim(3) pose-graph speed and robustness on synthetic graphs.
//
//   pgo_bench [--sizes 200,1000,5000] [--repeats 3] [--loops-per-100 2] [--false-loops 5] [--seed 1]
//             [--mu-factor 1.4] [--gnc-step-iterations 5]
//
// Each graph: n keyframes on a spiral of laps of 100 keyframes (radius 10 m, rising 1 m per lap);
// odometry edges (k, k+1) with a yaw and scale drift (0.6 rad and x1.8 over the whole graph) plus noise; three
// covisibility edges per vertex (k+2, k+3, k+4) from the drifted poses; true loop edges between
// the same place on consecutive laps (--loops-per-100 per lap, ground truth relative poses);
// --false-loops wrong loop edges between random far vertices ("same place"). Vertex 0 is fixed.
// Prints one table row per size: edges, times (median of the repeats), GNC and LM iterations,
// loops accepted / rejected (true and false counted separately), APE before and after.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "dsmloop/loop/pose_graph.h"
#include "bench_args.h"

using namespace dsmloop;
using dsmloop::bench::ArgReader;

namespace {

struct Args {
  std::vector<int> sizes = {200, 1000, 5000};
  int repeats = 3, loops_per_100 = 2, false_loops = 5, seed = 1;
  PoseGraphOptions options;  ///< --mu-factor, --gnc-step-iterations for experiments
};

constexpr const char* kUsage =
    "usage: pgo_bench [--sizes 200,1000,5000] [--repeats N] [--loops-per-100 N] [--false-loops N] [--seed N]\n"
    "                 [--mu-factor F] [--gnc-step-iterations N]";

Vec7 noise(std::mt19937& rng, double t, double r, double s) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec7 x;
  for (int k = 0; k < 3; ++k) x[k] = t * n(rng);
  for (int k = 3; k < 6; ++k) x[k] = r * n(rng);
  x[6] = s * n(rng);
  return x;
}

struct Graph {
  std::vector<Sim3> gt, drifted;
  std::vector<PoseGraphEdge> edges;
  std::vector<bool> is_false;
};

Graph makeGraph(int n, const Args& a) {
  std::mt19937 rng(static_cast<unsigned>(a.seed) * 7919u + static_cast<unsigned>(n));
  const double st = 0.02, sr = 0.01, ss = 0.01;
  Vec7 d;
  d << Vec3::Constant(1 / (st * st)), Vec3::Constant(1 / (sr * sr)), 1 / (ss * ss);
  const Mat7 info = d.asDiagonal();
  Graph g;
  for (int k = 0; k < n; ++k) {
    const double a_k = 2.0 * M_PI * k / 100.0;
    g.gt.emplace_back(so3Exp(Vec3(0.05 * std::sin(3 * a_k), 0.0, a_k)),
                      Vec3(10.0 * std::cos(a_k), 10.0 * std::sin(a_k), k / 100.0), 1.0);
  }
  Vec7 bias = Vec7::Zero();
  // The same total drift at every size (0.6 rad of yaw, x1.8 in scale over the graph), as when the
  // earlier loops have been closed already and the newest correction is about one loop's worth.
  bias[5] = 0.6 / n;
  bias[6] = 0.6 / n;
  g.drifted.push_back(g.gt[0]);
  for (int k = 0; k + 1 < n; ++k) {
    const Sim3 rel = g.gt[k].inverse() * g.gt[k + 1] * Sim3::exp(bias + noise(rng, 0.3 * st, 0.3 * sr, 0.3 * ss));
    g.drifted.push_back(g.drifted.back() * rel);
    g.edges.push_back({k, k + 1, rel, info, PoseGraphEdgeKind::Odometry});
  }
  for (int k = 0; k < n; ++k) {
    for (int s = 2; s <= 4; ++s) {
      if (k + s < n) g.edges.push_back({k, k + s, g.drifted[k].inverse() * g.drifted[k + s], info / s, PoseGraphEdgeKind::Covisibility});
    }
  }
  g.is_false.assign(g.edges.size(), false);
  std::uniform_int_distribution<int> offset(0, 99);
  for (int lap = 1; lap * 100 < n; ++lap) {
    for (int l = 0; l < a.loops_per_100; ++l) {
      const int j = lap * 100 + offset(rng);
      if (j >= n) continue;
      const int i = j - 100;
      g.edges.push_back({j, i, g.gt[j].inverse() * g.gt[i], info, PoseGraphEdgeKind::Loop});
      g.is_false.push_back(false);
    }
  }
  std::uniform_int_distribution<int> vertex(0, n - 1);
  for (int added = 0; added < a.false_loops;) {
    const int i = vertex(rng), j = vertex(rng);
    const int phase = std::abs(i - j) % 100;
    if (std::min(phase, 100 - phase) < 25) continue;  // a different place on the lap
    g.edges.push_back({std::max(i, j), std::min(i, j), Sim3::exp(noise(rng, 0.5, 0.2, 0.05)), info, PoseGraphEdgeKind::Loop});
    g.is_false.push_back(true);
    ++added;
  }
  return g;
}

double ape(const std::vector<Sim3>& est, const std::vector<Sim3>& gt) {
  double s = 0;
  for (size_t k = 0; k < est.size(); ++k) s += (est[k].translation() - gt[k].translation()).squaredNorm();
  return std::sqrt(s / static_cast<double>(est.size()));
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  ArgReader r(argc, argv, kUsage);
  while (r.next()) {
    if (r.is("--sizes")) a.sizes = r.intList(10);
    else if (r.is("--repeats")) a.repeats = r.intValue(1);
    else if (r.is("--loops-per-100")) a.loops_per_100 = r.intValue(0);
    else if (r.is("--false-loops")) a.false_loops = r.intValue(0);
    else if (r.is("--seed")) a.seed = r.intValue(0);
    else if (r.is("--mu-factor")) a.options.gnc_mu_factor = r.doubleValue();
    else if (r.is("--gnc-step-iterations")) a.options.gnc_solver_iterations = r.intValue(1);
    else r.usage();
  }
  std::printf("%6s %6s %5s %5s | %9s %9s | %4s %4s | %9s %9s | %8s %8s | %s\n", "kf", "edges", "loops", "false",
              "med ms", "min ms", "gnc", "lm", "true acc", "false rej", "APE0 m", "APE m", "rolled back");
  for (int n : a.sizes) {
    const Graph g = makeGraph(n, a);
    std::vector<double> times;
    PoseGraphResult res;
    for (int rep = 0; rep < a.repeats; ++rep) {
      res = optimisePoseGraph(g.drifted, g.edges, {0}, a.options);
      times.push_back(res.time_ms);
    }
    std::sort(times.begin(), times.end());
    int loops = 0, falses = 0, true_acc = 0, false_rej = 0;
    for (size_t k = 0; k < g.edges.size(); ++k) {
      if (g.edges[k].kind != PoseGraphEdgeKind::Loop) continue;
      ++loops;
      if (g.is_false[k]) {
        ++falses;
        false_rej += res.loop_inlier[k] ? 0 : 1;
      } else {
        true_acc += res.loop_inlier[k] ? 1 : 0;
      }
    }
    std::printf("%6d %6zu %5d %5d | %9.1f %9.1f | %4d %4d | %4d/%-4d %4d/%-4d | %8.3f %8.3f | %s\n", n, g.edges.size(),
                loops, falses, times[times.size() / 2], times.front(), res.gnc_iterations, res.solver_iterations,
                true_acc, loops - falses, false_rej, falses, ape(g.drifted, g.gt), ape(res.S_world_cam, g.gt),
                res.rolled_back ? res.reason.c_str() : "no");
    std::fflush(stdout);
  }
  return 0;
}
