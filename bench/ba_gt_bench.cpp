// Is the window BA's optimum at the ground truth? A diagnostic for datasets with ground truth.
//
//   ba_gt_bench DATASET [--frames N] [--every K] [--reverse] [--from F] [--to F] [--iterations I] [--focal]
//
// Runs the system (deterministic mode) over the first N frames of DATASET. At every K-th window
// BA whose newest keyframe lies in frames [F, T] it solves the window's problem from the same
// state in three ways, restoring the state after each, then lets the system go on with its own:
//   own  the BA as configured but with I iterations and no early stop (its own optimum);
//   gt+  every window keyframe moved to the ground truth (a Sim(3) fitted to the window's
//        estimated positions), each point's depth swept over x0.5..x2 under the capped energy,
//        then the same BA;
//   gtf  only the free keyframes moved to the ground truth, aligned on the fixed keyframes
//        (which keep their estimated poses), swept and solved the same way.
// All are compared under one energy that does not depend on the BA's observation mask: every
// observation of every host point, capped at the outlier level, per observation. Per BA it
// prints those energies and the summed keyframe-to-keyframe rotation (deg) of the free
// keyframes for the ground truth, own, gt+ and gtf. gt+ lower than own: a window consistent
// with the truth fits better; gtf lower than own: the BA misses a better optimum for its gauge.
// --focal also solves the window from the own optimum with fx, fy scaled by 0.97..1.03.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "dsmloop/geometry/umeyama.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/mapping/photometric_ba.h"
#include "dsmloop/system/system.h"
#include "dsmloop/util/error.h"
#include "bench_args.h"
#include "bench_window_state.h"

#include <tbb/parallel_for.h>

using namespace dsmloop;
using dsmloop::bench::ArgReader;
using dsmloop::bench::restore;
using dsmloop::bench::save;
using dsmloop::bench::WindowState;

namespace {
struct Args {
  std::string dataset;
  int frames = 200, every = 1, iterations = 20;
  long from = 0, to = -1;
  bool reverse = false, focal = false;
};

constexpr const char* kUsage =
    "usage: ba_gt_bench DATASET [--frames N] [--every K] [--reverse] [--from F] [--to F] [--iterations I] [--focal]";

Args parse(int argc, char** argv) {
  Args a;
  ArgReader r(argc, argv, kUsage);
  while (r.next()) {
    if (r.is("--frames")) a.frames = r.intValue(1);
    else if (r.is("--every")) a.every = r.intValue(1);
    else if (r.is("--iterations")) a.iterations = r.intValue(1);
    else if (r.is("--from")) a.from = r.longValue(0);
    else if (r.is("--to")) a.to = r.longValue(-1);
    else if (r.is("--reverse")) a.reverse = true;
    else if (r.is("--focal")) a.focal = true;
    else r.positional(a.dataset);
  }
  if (a.dataset.empty()) r.usage();
  return a;
}

double angleDeg(const SE3& T) { return 2.0 * std::acos(std::min(1.0, std::abs(T.quat().w()))) * 180.0 / M_PI; }

// Summed rotation angle between consecutive (in frame order) keyframes of `idx`.
double pathAngle(const std::vector<SE3>& T, std::vector<size_t> idx, const std::vector<Keyframe*>& w) {
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return w[a]->frame_index < w[b]->frame_index; });
  double sum = 0;
  for (size_t i = 1; i < idx.size(); ++i) sum += angleDeg(T[idx[i - 1]].inverse() * T[idx[i]]);
  return sum;
}

std::vector<SE3> poses(const std::vector<Keyframe*>& w) {
  std::vector<SE3> T;
  for (const Keyframe* k : w) T.push_back(k->T_world_cam);
  return T;
}


// The BA's objective made independent of its observation mask: every observation of every host
// point (outliers included) in every other keyframe, its energy capped at the outlier level;
// an observation outside the image costs the cap. Per observation.
double cappedEnergy(const std::vector<Keyframe*>& w, size_t targets_only, const PinholeCamera& cam,
                    const BundleAdjustmentOptions& o) {
  const double cap = o.outlier_rms * o.outlier_rms * kPatternSize;
  double sum = 0;
  long n = 0;
  for (size_t h = 0; h + targets_only < w.size(); ++h) {
    const auto& pts = w[h]->points;
    std::vector<double> e(pts.size(), 0.0);
    tbb::parallel_for(size_t(0), pts.size(), [&](size_t i) {
      for (size_t t = 0; t < w.size(); ++t) {
        if (t == h) continue;
        const ObservationJacobian J = observationJacobian(pts[i], *w[h], *w[t], cam, o);
        e[i] += J.valid ? std::min(J.energy, cap) : cap;
      }
    });
    for (double x : e) sum += x;
    n += static_cast<long>(pts.size() * (w.size() - 1));
  }
  return n ? sum / static_cast<double>(n) : 0;
}

// Each host point's inverse depth set to the best of a log-spaced sweep (x0.5 .. x2) around its
// own under the capped energy, the poses held: depths that fit ground-truth poses before the BA
// decides its observation mask.
void sweepDepths(const std::vector<Keyframe*>& w, size_t targets_only, const PinholeCamera& cam,
                 const BundleAdjustmentOptions& o) {
  const double cap = o.outlier_rms * o.outlier_rms * kPatternSize;
  constexpr int kSteps = 41;
  for (size_t h = 0; h + targets_only < w.size(); ++h) {
    auto& pts = w[h]->points;
    tbb::parallel_for(size_t(0), pts.size(), [&](size_t i) {
      MapPoint& p = pts[i];
      const double id0 = p.idepth;
      double best = 1e300, best_id = id0;
      for (int s = 0; s < kSteps; ++s) {
        const double id = id0 * std::pow(2.0, -1.0 + 2.0 * s / (kSteps - 1));
        double e = 0;
        for (size_t t = 0; t < w.size(); ++t) {
          if (t == h) continue;
          const ObservationJacobian J = observationJacobian(p, id, *w[h], w[h]->T_world_cam, w[h]->light, *w[t],
                                                            w[t]->T_world_cam, w[t]->light, cam, o);
          e += J.valid ? std::min(J.energy, cap) : cap;
        }
        if (e < best) { best = e; best_id = id; }
      }
      p.idepth = static_cast<float>(best_id);
    });
  }
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  try {
    DatasetOptions dso;
    dso.reverse = a.reverse;
    dso.max_frames = a.frames;
    auto ds = openDataset(a.dataset, dso);
    const auto gt = ds->groundTruth();
    if (!gt) throw InputError(a.dataset, "the dataset has no ground truth");
    std::map<int64_t, SE3> gt_at;
    for (size_t i = 0; i < gt->t_ns.size(); ++i) gt_at[gt->t_ns[i]] = gt->T_world_cam[i];
    FrameStreamOptions fso;
    fso.photometric = false;
    FrameStream stream(*ds, fso);
    const PinholeCamera cam = stream.camera();
    SystemOptions so;
    so.mapping_thread = false;
    so.vocabulary = "none";
    System system(cam, so);
    BundleAdjustmentOptions bo = so.ba;
    bo.iterations = a.iterations;
    bo.min_relative_decrease = 0;
    int calls = 0, compared = 0;
    double sum_own = 0, sum_gt = 0, sum_gtp = 0, ang_own = 0, ang_gtp = 0, ang_gt = 0;
    int gt_lower = 0, n_gtf = 0, gtf_lower = 0;
    double sum_gtf = 0, sum_own_f = 0;
    std::printf("# frames(first..last) kfs free | capped E/obs: start | own (residuals) | gt swept | gt+ (residuals) | gtf | rot sum deg: gt own gt+ gtf\n");
    system.setBundleAdjustmentHook([&](const std::vector<Keyframe*>& w, size_t targets_only) {
      if (calls++ % a.every != 0) return;
      const Keyframe& newest = *w[std::max_element(w.begin(), w.end(), [](const Keyframe* x, const Keyframe* y) {
                                    return x->frame_index < y->frame_index;
                                  }) - w.begin()];
      const long f = static_cast<long>(newest.frame_index);
      if (f < a.from || (a.to >= 0 && f > a.to)) return;
      std::vector<Vec3> p_est, p_gt;
      std::vector<SE3> T_gt;
      for (const Keyframe* k : w) {
        auto it = gt_at.find(k->t_ns);
        if (it == gt_at.end()) return;
        T_gt.push_back(it->second);
        p_gt.push_back(it->second.translation());
        p_est.push_back(k->T_world_cam.translation());
      }
      const Sim3 S = umeyamaAlignment(p_gt, p_est, true).S_b_a;
      std::vector<size_t> free_idx;
      for (size_t i = 0; i < w.size(); ++i)
        if (!w[i]->fixed) free_idx.push_back(i);
      if (free_idx.size() < 2) return;
      std::vector<SE3> T_gt_est;  // ground truth in the estimate's frame and scale
      for (const SE3& T : T_gt)
        T_gt_est.emplace_back(S.quat() * T.quat(), S.scale() * (S.quat() * T.translation()) + S.translation());

      const WindowState s0 = save(w);
      const double c0 = cappedEnergy(w, targets_only, cam, bo);
      const BundleAdjustmentReport r_own = bundleAdjust(w, cam, bo, targets_only);
      const double c_own = cappedEnergy(w, targets_only, cam, bo);
      const std::vector<SE3> T_own = poses(w);
      if (a.focal) {
        // From the own optimum, the same window at scaled focal lengths: which one fits best?
        const WindowState s_own = save(w);
        std::printf("focal");
        for (double f : {0.97, 0.98, 0.99, 1.0, 1.01, 1.02, 1.03}) {
          PinholeCamera c = cam;
          c.fx *= f;
          c.fy *= f;
          bundleAdjust(w, c, bo, targets_only);
          std::printf(" %.2f:%.2f", f, cappedEnergy(w, targets_only, c, bo));
          restore(w, s_own);
        }
        std::printf("\n");
      }
      restore(w, s0);
      for (size_t i = 0; i < w.size(); ++i) w[i]->T_world_cam = T_gt_est[i];
      sweepDepths(w, targets_only, cam, bo);
      const double c_gt = cappedEnergy(w, targets_only, cam, bo);
      const BundleAdjustmentReport r_gtp = bundleAdjust(w, cam, bo, targets_only);
      const double c_gtp = cappedEnergy(w, targets_only, cam, bo);
      const std::vector<SE3> T_gtp = poses(w);
      restore(w, s0);
      // Only the free keyframes at the ground truth, aligned on the fixed ones (which keep their
      // estimated poses): is the BA's own optimum the best fit to its gauge?
      double c_gtf = -1, a_gtf = 0;
      {
        std::vector<Vec3> pf_est, pf_gt;
        for (size_t i = 0; i < w.size(); ++i)
          if (w[i]->fixed) {
            pf_est.push_back(w[i]->T_world_cam.translation());
            pf_gt.push_back(T_gt[i].translation());
          }
        const UmeyamaResult uf = pf_est.size() >= 3 ? umeyamaAlignment(pf_gt, pf_est, true) : UmeyamaResult{};
        if (pf_est.size() >= 3 && !uf.degenerate) {
          const Sim3& F = uf.S_b_a;
          for (size_t i : free_idx)
            w[i]->T_world_cam = SE3(F.quat() * T_gt[i].quat(), F.scale() * (F.quat() * T_gt[i].translation()) + F.translation());
          sweepDepths(w, targets_only, cam, bo);
          bundleAdjust(w, cam, bo, targets_only);
          c_gtf = cappedEnergy(w, targets_only, cam, bo);
          a_gtf = pathAngle(poses(w), free_idx, w);
          restore(w, s0);
        }
      }
      const double a_gt = pathAngle(T_gt_est, free_idx, w), a_own = pathAngle(T_own, free_idx, w),
                   a_gtp = pathAngle(T_gtp, free_idx, w);
      ++compared;
      sum_own += c_own;
      sum_gt += c_gt;
      sum_gtp += c_gtp;
      ang_gt += a_gt;
      ang_own += a_own;
      ang_gtp += a_gtp;
      if (c_gtp < c_own) ++gt_lower;
      size_t first = SIZE_MAX, last = 0;
      for (size_t i : free_idx) {
        first = std::min(first, w[i]->frame_index);
        last = std::max(last, w[i]->frame_index);
      }
      std::printf("%zu..%zu %zu %zu | %.2f | %.2f (%d) | %.2f | %.2f (%d) | %.2f | %.3f %.3f %.3f %.3f\n", first, last,
                  w.size(), free_idx.size(), c0, c_own, r_own.residuals, c_gt, c_gtp, r_gtp.residuals, c_gtf, a_gt, a_own, a_gtp,
                  a_gtf);
      if (c_gtf >= 0) {
        ++n_gtf;
        if (c_gtf < c_own) ++gtf_lower;
        sum_gtf += c_gtf;
        sum_own_f += c_own;
      }
      std::fflush(stdout);
    });
    while (auto fr = stream.next()) {
      cv::Mat img = fr->image;
      if (img.type() != CV_8U) img.convertTo(img, CV_8U);
      system.addFrame(fr->index, fr->t_ns, img, fr->exposure_ms.value_or(0.0));
    }
    system.finish();
    if (compared == 0) {
      std::printf("no BA compared (no initialisation, or no window in the frame range)\n");
      return 1;
    }
    std::printf("compared %d window BAs: mean capped E/obs own %.3f, gt swept %.3f, gt+ %.3f; gt+ lower than own in %d\n", compared,
                sum_own / compared, sum_gt / compared, sum_gtp / compared, gt_lower);
    std::printf("free keyframes at the ground truth aligned on the fixed ones (gtf), %d BAs: mean capped E/obs own %.3f, gtf %.3f; gtf lower in %d\n",
                n_gtf, n_gtf ? sum_own_f / n_gtf : 0.0, n_gtf ? sum_gtf / n_gtf : 0.0, gtf_lower);
    std::printf("free keyframes' rotation summed over the BAs: gt %.2f deg, own %.2f (%+.2f %%), gt+ %.2f (%+.2f %%)\n", ang_gt,
                ang_own, 100.0 * (ang_own / ang_gt - 1), ang_gtp, 100.0 * (ang_gtp / ang_gt - 1));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ba_gt_bench: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
