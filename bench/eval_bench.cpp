// Speed of trajectory reading and evaluation (association, Umeyama alignment, APE, RPE) on evo's
// reference trajectories in ../shared/data/reference/evo, and of the geometry kernels used by it
// (Umeyama on many points, the Ceres SE3/Sim3 manifolds).
//   build/bench/eval_bench [--data DIR] [--repeat N]     (run from the repository root)
#include <fmt/format.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "dsmloop/eval/eval.h"
#include "dsmloop/geometry/manifolds.h"
#include "dsmloop/geometry/umeyama.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/timer.h"

using namespace dsmloop;

namespace {

template <class F>
double bestMs(int repeat, F&& f) {
  double best = 1e300;
  for (int i = 0; i < repeat; ++i) {
    Timer t;
    f();
    best = std::min(best, t.elapsedMs());
  }
  return best;
}

volatile double g_sink = 0;  // keeps results alive so the timed work is not optimised away

}  // namespace

int main(int argc, char** argv) {
  std::string data = "../shared/data/reference/evo";  // relative to the repository root
  int repeat = 5;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--data") && i + 1 < argc) data = argv[++i];
    else if (!std::strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = std::max(1, std::atoi(argv[++i]));
    else {
      std::fprintf(stderr, "usage: eval_bench [--data DIR] [--repeat N]\n");
      return 2;
    }
  }
  std::printf("best of %d runs\n\n", repeat);

  struct Case {
    const char* name;
    const char* ref;
    const char* est;
    bool align, scale;
  };
  const Case cases[] = {
      {"fr1_xyz ORB keyframes, Sim(3)", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", true, true},
      {"fr2_desk ORB, Sim(3)", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", true, true},
      {"KITTI 00 S-PTAM, SE(3)", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", true, false},
      {"EuRoC V1_02, Sim(3)", "V102_groundtruth.csv", "V102.txt", true, true},
  };
  if (std::filesystem::exists(data + "/" + cases[0].ref)) {
    std::printf("%-32s %7s %7s %7s %10s %10s %12s %12s\n", "case", "ref", "est", "pairs", "read [ms]", "eval [ms]",
                "APE rmse", "RPE rmse");
    TrajectoryReadOptions read;
    read.allow_duplicate_timestamps = true;
    for (const Case& c : cases) {
      Trajectory ref, est;
      const double read_ms = bestMs(repeat, [&] {
        ref = readTrajectory(data + "/" + c.ref, TrajectoryFormat::Auto, read);
        est = readTrajectory(data + "/" + c.est, TrajectoryFormat::Auto, read);
      });
      EvalOptions o;
      o.align = c.align;
      o.correct_scale = c.scale;
      EvalResult r;
      const double eval_ms = bestMs(repeat, [&] { r = evaluate(ref, est, o); });
      std::printf("%-32s %7zu %7zu %7zu %10.2f %10.2f %12.6f %12.6f\n", c.name, ref.size(), est.size(),
                  r.association.size(), read_ms, eval_ms, r.ape.stats.rmse, r.rpe.stats.rmse);
    }
  } else {
    std::printf("(no reference trajectories in %s: trajectory cases skipped)\n", data.c_str());
  }

  std::mt19937 rng(1);
  std::normal_distribution<double> g(0.0, 1.0);
  const size_t n = 1000000;
  std::vector<Vec3> a(n), b(n);
  const Sim3 S(so3Exp(Vec3(0.1, 0.2, 0.3)), Vec3(1, 2, 3), 1.5);
  for (size_t i = 0; i < n; ++i) {
    a[i] = Vec3(g(rng), g(rng), g(rng));
    b[i] = S * a[i];
  }
  const double umeyama_ms = bestMs(repeat, [&] { g_sink = umeyamaAlignment(a, b, true).rmse; });
  std::printf("\nUmeyama Sim(3), %zu points: %.1f ms\n", n, umeyama_ms);

  const int calls = 1000000;
  double x[8], y[8], J[56];
  toParams(Sim3::exp((Vec7() << 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7).finished()), x);
  Vec7 d;
  d << 1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3, 7e-3;
  const SE3Manifold se3m;
  const Sim3Manifold sim3m;
  const double se3_plus = bestMs(repeat, [&] {
    for (int i = 0; i < calls; ++i) {
      se3m.Plus(x, d.data(), y);
      g_sink = g_sink + y[0];
    }
  });
  const double sim3_plus = bestMs(repeat, [&] {
    for (int i = 0; i < calls; ++i) {
      sim3m.Plus(x, d.data(), y);
      g_sink = g_sink + y[0];
    }
  });
  const double sim3_jac = bestMs(repeat, [&] {
    for (int i = 0; i < calls; ++i) {
      sim3m.PlusJacobian(x, J);
      g_sink = g_sink + J[3];
    }
  });
  std::printf("SE3Manifold::Plus %.1f ns, Sim3Manifold::Plus %.1f ns, Sim3Manifold::PlusJacobian %.1f ns per call\n",
              se3_plus * 1e6 / calls, sim3_plus * 1e6 / calls, sim3_jac * 1e6 / calls);
  return 0;
}
