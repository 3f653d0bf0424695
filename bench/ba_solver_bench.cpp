// Hand-written photometric BA against the same problem solved by Ceres.
//
//   ba_solver_bench DATASET [--frames N] [--every K] [--reverse] [--threads T] [--sparse] [--tol X]
//
// Runs the system (deterministic mode) over the first N frames of DATASET; at every K-th window
// BA it solves the window's problem with both solvers from the same state (restoring the state
// after each), then lets the system go on with its own BA. Prints one line per compared BA and
// a summary: time, final energy, and how the final energies compare.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/mapping/photometric_ba_ceres.h"
#include "dsmloop/system/system.h"
#include "dsmloop/util/error.h"
#include "bench_args.h"
#include "bench_window_state.h"
#include "dsmloop/util/timer.h"

using namespace dsmloop;
using dsmloop::bench::ArgReader;
using dsmloop::bench::restore;
using dsmloop::bench::save;
using dsmloop::bench::WindowState;

namespace {
struct Args {
  std::string dataset;
  int frames = 200, every = 5, threads = 1;
  bool reverse = false, sparse = false;
  double tol = -1;
};

constexpr const char* kUsage =
    "usage: ba_solver_bench DATASET [--frames N] [--every K] [--reverse] [--threads T] [--sparse] [--tol X]";

Args parse(int argc, char** argv) {
  Args a;
  ArgReader r(argc, argv, kUsage);
  while (r.next()) {
    if (r.is("--frames")) a.frames = r.intValue(1);
    else if (r.is("--every")) a.every = r.intValue(1);
    else if (r.is("--threads")) a.threads = r.intValue(1);
    else if (r.is("--reverse")) a.reverse = true;
    else if (r.is("--sparse")) a.sparse = true;
    else if (r.is("--tol")) a.tol = r.doubleValue();
    else r.positional(a.dataset);
  }
  if (a.dataset.empty()) r.usage();
  return a;
}

struct Tally {
  std::vector<double> ms;
  double energy_sum = 0;
  int iterations = 0;
};
double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  try {
    DatasetOptions dso;
    dso.reverse = a.reverse;
    dso.max_frames = a.frames;
    auto ds = openDataset(a.dataset, dso);
    FrameStreamOptions fso;
    fso.photometric = false;
    FrameStream stream(*ds, fso);
    const PinholeCamera cam = stream.camera();
    SystemOptions so;
    so.mapping_thread = false;
    so.vocabulary = "none";
    System system(cam, so);
    Tally own, ceres;
    int calls = 0, compared = 0, ceres_lower = 0;
    double worst_rel = 0;  // largest (E_ceres - E_own) / E_own
    CeresBundleAdjustmentOptions co;
    co.threads = a.threads;
    co.dense_schur = !a.sparse;
    co.function_tolerance = a.tol;
    std::printf("# kfs points residuals | own: ms iterations E0 E1 | ceres: ms iterations E0 E1\n");
    system.setBundleAdjustmentHook([&](const std::vector<Keyframe*>& w, size_t targets_only) {
      if (calls++ % a.every != 0) return;
      const WindowState s0 = save(w);
      Timer t1;
      const BundleAdjustmentReport r1 = bundleAdjust(w, cam, so.ba, targets_only);
      const double ms1 = t1.elapsedMs();
      restore(w, s0);
      Timer t2;
      const BundleAdjustmentReport r2 = bundleAdjustCeres(w, cam, so.ba, targets_only, co);
      const double ms2 = t2.elapsedMs();
      restore(w, s0);
      ++compared;
      own.ms.push_back(ms1);
      ceres.ms.push_back(ms2);
      own.energy_sum += r1.final_energy;
      ceres.energy_sum += r2.final_energy;
      own.iterations += r1.iterations;
      ceres.iterations += r2.iterations;
      if (r2.final_energy < r1.final_energy) ++ceres_lower;
      worst_rel = std::max(worst_rel, (r2.final_energy - r1.final_energy) / std::max(r1.final_energy, 1e-12));
      std::printf("%zu %d %d | %.1f %d %.6g %.6g | %.1f %d %.6g %.6g\n", w.size(), r1.points, r1.residuals, ms1, r1.iterations,
                  r1.initial_energy, r1.final_energy, ms2, r2.iterations, r2.initial_energy, r2.final_energy);
      std::fflush(stdout);
    });
    while (auto f = stream.next()) {
      cv::Mat img = f->image;
      if (img.type() != CV_8U) img.convertTo(img, CV_8U);
      system.addFrame(f->index, f->t_ns, img, f->exposure_ms.value_or(0.0));
    }
    system.finish();
    if (compared == 0) {
      std::printf("no BA compared (the system did not initialise?)\n");
      return 1;
    }
    std::printf("compared %d of %d window BAs (%s, %d Ceres thread%s)\n", compared, calls, co.dense_schur ? "DENSE_SCHUR" : "SPARSE_SCHUR",
                co.threads, co.threads == 1 ? "" : "s");
    std::printf("own:   median %.1f ms, mean %.2f iterations, sum of final energies %.6g\n", median(own.ms),
                static_cast<double>(own.iterations) / compared, own.energy_sum);
    std::printf("ceres: median %.1f ms, mean %.2f iterations, sum of final energies %.6g\n", median(ceres.ms),
                static_cast<double>(ceres.iterations) / compared, ceres.energy_sum);
    std::printf("ceres lower in %d of %d; largest relative excess of ceres's final energy %.4f\n", ceres_lower, compared, worst_rel);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ba_solver_bench: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
