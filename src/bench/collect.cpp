// The records of a bench folder: each run's outcome and APE (as `dsmloop eval --gt DATASET
// --est trajectory.txt --align sim3` computes it), eval.json per run, and the report files.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "dsmloop/bench/plan.h"
#include "dsmloop/bench/suite.h"
#include "dsmloop/eval/eval.h"
#include "dsmloop/eval/plot.h"
#include "dsmloop/eval/segments.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/util/atomic_file.h"
#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

namespace {

/// Ground truth per sequence and camera, read once.
class GroundTruths {
 public:
  /// The trajectory, or the error message in *error.
  const Trajectory* get(const PlanSequence& s, const std::string& camera, std::string* error) {
    const std::string key = s.name + "/" + camera;
    auto it = cache_.find(key);
    if (it == cache_.end()) {
      Entry e;
      try {
        TrajectoryReadOptions ro;  // as dsmloop eval reads a ground-truth file
        ro.allow_duplicate_timestamps = true;
        e.traj = s.groundtruth.empty() ? readDatasetGroundTruth(s.dataset, cameraIndex(camera))
                                       : readTrajectory(s.groundtruth, TrajectoryFormat::Auto, ro);
      } catch (const std::exception& ex) {
        e.error = ex.what();
      }
      it = cache_.emplace(key, std::move(e)).first;
    }
    if (!it->second.error.empty()) *error = "ground truth: " + it->second.error;
    return it->second.error.empty() ? &it->second.traj : nullptr;
  }

 private:
  struct Entry {
    Trajectory traj;
    std::string error;
  };
  std::map<std::string, Entry> cache_;
};

/// As dsmloop eval reads an estimate (repeated timestamps accepted, as evo does).
Trajectory readEstimate(const std::string& est_path) {
  TrajectoryReadOptions ro;
  ro.allow_duplicate_timestamps = true;
  return readTrajectory(est_path, TrajectoryFormat::Auto, ro);
}

/// dsmloop eval --align sim3: association within 10 ms, Umeyama Sim(3), APE of the translations.
EvalOptions sim3Options() {
  EvalOptions o;
  o.align = o.correct_scale = true;
  return o;
}
EvalResult evaluateTrajectory(const Trajectory& gt, const Trajectory& est) { return evaluate(gt, est, sim3Options(), false); }

/// Sets r.ok/r.ape/r.reason from the evaluation of r.trajectory (r.ok must hold before).
void addApe(RunRecord& r, const Trajectory* gt, const std::string& gt_error) {
  if (!r.ok) return;
  if (!gt) {
    r.ok = false, r.reason = gt_error;
    return;
  }
  Trajectory est;
  try {
    est = readEstimate(r.trajectory);
    r.ape = evaluateTrajectory(*gt, est).ape.stats.rmse;
  } catch (const std::exception& e) {
    r.ok = false, r.reason = std::string("evaluation failed: ") + e.what();
    return;
  }
  // Silent failures and the per-segment APE, from the run's tracking.csv when it has one (a
  // dsmloop run; another system's trajectory is one segment with no loss reported).
  try {
    const EvalOptions o = sim3Options();
    const fs::path log_path = fs::path(r.trajectory).parent_path() / "tracking.csv";
    std::error_code ec;
    const std::vector<TrackedFrame> log = fs::is_regular_file(log_path, ec) ? readTrackingLog(log_path.string()) : std::vector<TrackedFrame>{};
    const SilentFailureResult sf = countSilentFailures(*gt, est, log, o);
    r.silent = static_cast<long>(sf.failures.size());
    r.silent_checked = static_cast<long>(sf.checked);
    if (!log.empty()) {
      const PerSegmentResult ps = evaluatePerSegment(*gt, est, segmentsOfPoses(est, log, o.max_diff_s), o);
      r.ape_per_segment = ps.weighted_rmse;
      r.segments = static_cast<long>(ps.segments.size());
    }
  } catch (const std::exception&) {
    // too few poses, or a log of another run: the APE stands, these stay unknown
  }
}

void writeEvalJson(const std::string& run_dir, const RunRecord& r, const RunOutputs& o) {
  const auto known = [](long v) { return v >= 0 ? nlohmann::json(v) : nlohmann::json(nullptr); };
  nlohmann::json j = {{"ok", r.ok},           {"reason", r.reason},          {"ape_sim3_rmse", r.ok ? nlohmann::json(r.ape) : nlohmann::json(nullptr)},
                      {"frames", known(o.frames)}, {"frames_tracked", known(o.tracked)}, {"keyframes", known(o.keyframes)},
                      {"lost", known(o.lost)},    {"loops", o.loops},            {"fps", o.fps >= 0 ? nlohmann::json(o.fps) : nlohmann::json(nullptr)},
                      {"wall_s", o.status.wall_s},
                      {"silent_failures", known(r.silent)}, {"silent_checked", known(r.silent_checked)}, {"segments", known(r.segments)},
                      {"ape_per_segment", std::isfinite(r.ape_per_segment) ? nlohmann::json(r.ape_per_segment) : nlohmann::json(nullptr)}};
  writeFileAtomic((fs::path(run_dir) / "eval.json").string(), j.dump(2) + "\n");
}

RunRecord recordOf(const RunKey& k) {
  RunRecord r;
  r.method = k.method, r.seq = k.seq, r.camera = k.camera, r.dir = k.dir, r.run = k.run;
  return r;
}

RunRecord presetRecord(const RunKey& k, const std::string& run_dir, const Trajectory* gt, const std::string& gt_error) {
  const RunOutputs o = readRunOutputs(run_dir);
  RunRecord r = recordOf(k);
  r.reason = failureReason(o);
  r.ok = r.reason.empty();
  r.frames = o.frames, r.tracked = o.tracked, r.keyframes = o.keyframes, r.loops = o.loops;
  if (o.fps >= 0) r.fps = o.fps;
  if (o.status.present) r.wall_s = o.status.wall_s;
  r.trajectory = (fs::path(run_dir) / "trajectory.txt").string();
  addApe(r, gt, gt_error);
  if (o.status.present) writeEvalJson(run_dir, r, o);
  return r;
}

RunRecord externalRecord(const RunKey& k, const std::string& pattern, const Trajectory* gt, const std::string& gt_error) {
  RunRecord r = recordOf(k);
  r.trajectory = expandPattern(pattern, k);
  std::error_code ec;
  r.ok = fs::is_regular_file(r.trajectory, ec);
  if (!r.ok) r.reason = "no trajectory (" + r.trajectory + ")";
  addApe(r, gt, gt_error);
  return r;
}

const PlanSequence& findSequence(const BenchPlan& plan, const std::string& name) {
  for (const PlanSequence& s : plan.sequences)
    if (s.name == name) return s;
  throw InputError("sequence '" + name + "' is not in the plan");
}

/// At most n points, evenly picked (the top views of long sequences stay small).
std::vector<std::array<double, 2>> thinOut(const std::vector<Vec3>& pts, int ax, int ay, size_t n = 1500) {
  std::vector<std::array<double, 2>> out;
  const size_t step = std::max<size_t>(1, (pts.size() + n - 1) / n);
  for (size_t i = 0; i < pts.size(); i += step) out.push_back({pts[i][ax], pts[i][ay]});
  if (!pts.empty() && (pts.size() - 1) % step) out.push_back({pts.back()[ax], pts.back()[ay]});
  return out;
}

std::vector<TopView> medianTopViews(const BenchReport& rep, const BenchPlan& plan, GroundTruths& gts) {
  std::vector<TopView> views;
  for (const ReportRow& row : rep.rows)
    for (size_t m = 0; m < rep.methods.size(); ++m) {
      const int i = row.cells[m].median_run;
      if (i < 0) continue;
      const RunRecord& r = rep.runs[static_cast<size_t>(i)];
      std::string err;
      const Trajectory* gt = gts.get(findSequence(plan, r.seq), r.camera, &err);
      if (!gt) continue;
      try {
        const EvalResult e = evaluateTrajectory(*gt, readEstimate(r.trajectory));
        const PlotData d = preparePlot(e, "auto");
        const char* names = "xyz";
        views.push_back({r.seq, r.camera, r.method, std::string{names[d.ax], names[d.ay]}, thinOut(d.ref, d.ax, d.ay),
                         thinOut(d.est, d.ax, d.ay)});
      } catch (const std::exception&) {
        // the run evaluated a moment ago; a file changed since then: no top view
      }
    }
  return views;
}

void writeFile(const fs::path& p, const std::string& text) { writeFileAtomic(p.string(), text, true); }

}  // namespace

std::vector<RunRecord> collectRecords(const BenchPlan& plan, const std::string& dir) {
  GroundTruths gts;
  std::vector<RunRecord> records;
  for (const PlanMethod& m : plan.methods)
    for (const RunKey& k : planRuns(plan, m)) {
      std::string gt_error;
      const Trajectory* gt = gts.get(findSequence(plan, k.seq), k.camera, &gt_error);
      records.push_back(m.preset() ? presetRecord(k, (fs::path(dir) / runSubdir(k)).string(), gt, gt_error)
                                   : externalRecord(k, m.pattern, gt, gt_error));
    }
  return records;
}

BenchReport writeReport(const std::string& dir) {
  const BenchPlan plan = readPlan(dir);
  std::vector<MethodInfo> methods;
  for (const PlanMethod& m : plan.methods) methods.push_back({m.name, m.loops});
  const BenchReport rep = makeReport(plan.title, methods, collectRecords(plan, dir));
  GroundTruths gts;
  const fs::path d(dir);
  std::string md = reportMarkdown(rep);
  for (const std::string& s : plan.skipped) md += "\nSkipped: " + s + "\n";
  writeFile(d / "report.md", md);
  writeFile(d / "report.csv", reportCsv(rep));
  writeFile(d / "report.json", reportJson(rep));
  writeFile(d / "report.html", reportHtml(rep, medianTopViews(rep, plan, gts)));
  return rep;
}

}  // namespace dsmloop::bench
