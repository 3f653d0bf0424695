// dsmloop eval --gt FILE_OR_DATASET --est FILE (or evo-style: dsmloop eval REF EST -as): absolute
// and relative pose error of an estimated trajectory against a reference, computed as evo_ape /
// evo_rpe do (same association, alignment, statistics).
#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "commands.h"
#include "dsmloop/util/atomic_file.h"
#include "dsmloop/eval/eval.h"
#include "dsmloop/eval/plot.h"
#include "dsmloop/eval/segments.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/loop/loop_io.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options_io.h"

namespace dsmloop::app {
namespace {

struct EvalCliArgs {
  std::string ref_pos, est_pos;  ///< evo-style positionals
  std::string gt, est;           ///< the issue's form: --gt FILE_OR_DATASET --est FILE
  std::string ref_path, est_path;  ///< resolved from the two above
  std::string ref_format = "auto", est_format = "auto";
  std::string metric = "both";
  std::string config;
  std::string align_mode;  ///< --align sim3|se3|none ("" : not given)
  bool flag_a = false;     ///< evo's -a
  std::string rpe_unit;    ///< --rpe-unit frames|m ("" : not given)
  int camera = 0;          ///< --camera for a dataset folder as --gt
  std::string json_out, aligned_out, errors_out;
  bool json_stdout = false;  ///< --json without a value: the JSON object alone on stdout
  bool delta_unit_given = false;
  std::string json_file;  ///< --json-file FILE
  std::string plot_out, plot_plane = "auto", loops_file;
  bool strict_stamps = false;
  std::string tracking;   ///< --tracking FILE: the run's tracking.csv ("" : beside the estimate)
  bool per_segment = false, silent = false;
  SilentFailureOptions silent_options;
  EvalOptions options;
};

/// The run's per-frame log: --tracking FILE, else tracking.csv beside the estimate; "" when
/// neither is there and `required` is false.
std::string trackingLogPath(const EvalCliArgs& a, bool required) {
  if (!a.tracking.empty()) return a.tracking;
  const std::filesystem::path p = std::filesystem::path(a.est_path).parent_path() / "tracking.csv";
  std::error_code ec;
  if (std::filesystem::is_regular_file(p, ec)) return p.string();
  if (required)
    throw InputError(a.est_path, "--per-segment needs the run's tracking.csv (its segments): none beside the estimate; give --tracking FILE");
  return "";
}

std::string perSegmentText(const PerSegmentResult& ps) {
  size_t scored = 0;
  for (const SegmentScore& sc : ps.segments) scored += sc.scored;
  std::string s = fmt::format("\nAPE per map segment, each aligned on its own ({} segments, {} scored)\n", ps.segments.size(), scored);
  s += fmt::format("{:>8} {:>7} {:>10} {:>9} {:>12}\n", "segment", "poses", "path [m]", "scale", "rmse");
  for (const SegmentScore& sc : ps.segments)
    s += sc.scored ? fmt::format("{:>8} {:>7} {:>10.3f} {:>9.4g} {:>12.6f}\n", sc.segment, sc.poses, sc.path_m, sc.scale, sc.ape.rmse)
                   : fmt::format("{:>8} {:>7} {:>10.3f} {:>9} {:>12}\n", sc.segment, sc.poses, sc.path_m, "-", "not scored");
  s += fmt::format("frame-weighted mean rmse {:.6f} over {} poses ({} in segments not scored)\n", ps.weighted_rmse, ps.poses_scored,
                   ps.poses_unscored);
  return s;
}

std::string silentText(const SilentFailureResult& sf, const SilentFailureOptions& o, bool with_log) {
  std::string s = fmt::format(
      "\nsilent failures: {} of {} frames checked{} (relative pose over {} frames; translation error above max({:g} x median "
      "{:.6f} m, {:g} % of the path), rotation error above {:g} deg (median {:.4f} deg))\n",
      sf.failures.size(), sf.checked, with_log ? "" : " (no tracking log: one segment, every pose counted as not reported lost)",
      o.window, o.median_factor, sf.median_t, 100 * o.path_share, o.angle_deg, sf.median_r_deg);
  for (size_t k = 0; k < sf.failures.size() && k < 10; ++k) {
    const SilentFailure& f = sf.failures[k];
    s += fmt::format("  t {:.6f} s (from {:.6f}, segment {}): translation {:.6f} m over {:.4f} m of path, rotation {:.3f} deg\n",
                     static_cast<double>(f.t_ns) * 1e-9, static_cast<double>(f.from_t_ns) * 1e-9, f.segment, f.t_err, f.path_m,
                     f.r_err_deg);
  }
  if (sf.failures.size() > 10) s += fmt::format("  ... {} more (--json FILE lists up to 100)\n", sf.failures.size() - 10);
  return s;
}

nlohmann::json statsJson(const MetricResult& m) {
  nlohmann::json j;
  j["title"] = m.title;
  j["unit"] = m.unit;
  j["count"] = m.stats.count;
  j["n"] = m.stats.count;
  if (m.stats.count) {
    j["rmse"] = m.stats.rmse;
    j["mean"] = m.stats.mean;
    j["median"] = m.stats.median;
    j["std"] = m.stats.std;
    j["min"] = m.stats.min;
    j["max"] = m.stats.max;
    j["sse"] = m.stats.sse;
  }
  return j;
}

/// The statistics object: rmse, mean, median, std, min, max, sse, n, scale (null when empty).
nlohmann::json summaryJson(const MetricResult& m, double scale) {
  nlohmann::json j;
  const bool any = m.stats.count > 0;
  const auto v = [&](double x) { return any ? nlohmann::json(x) : nlohmann::json(nullptr); };
  j["rmse"] = v(m.stats.rmse);
  j["mean"] = v(m.stats.mean);
  j["median"] = v(m.stats.median);
  j["std"] = v(m.stats.std);
  j["min"] = v(m.stats.min);
  j["max"] = v(m.stats.max);
  j["sse"] = v(m.stats.sse);
  j["n"] = m.stats.count;
  j["scale"] = scale;
  j["unit"] = m.unit;
  return j;
}

/// evo's pretty_str layout: right-aligned names, a tab, 6 decimals.
std::string statsText(const MetricResult& m) {
  if (!m.stats.count) return m.title + "\n";
  std::string s = m.title + "\n\n";
  const auto line = [&](const char* name, double v) { s += fmt::format("{:>10}\t{:.6f}\n", name, v); };
  line("max", m.stats.max);
  line("mean", m.stats.mean);
  line("median", m.stats.median);
  line("min", m.stats.min);
  line("rmse", m.stats.rmse);
  line("sse", m.stats.sse);
  line("std", m.stats.std);
  return s;
}

void writeText(const std::string& path, const std::string& text) {
  writeFileAtomic(path, text, true);
}

std::string errorsCsv(const MetricResult& ape, const MetricResult& rpe) {
  std::string s = "#metric,timestamp [ns],error [" + ape.unit + "]\n";
  for (const MetricResult* m : {&ape, &rpe})
    for (size_t i = 0; i < m->errors.size(); ++i) s += fmt::format("{},{},{}\n", m->name, m->t_ns[i], m->errors[i]);
  return s;
}

/// An SVG of the reference (grey) and the aligned estimate (coloured by APE, blue = 0 to red = max)
/// seen in a coordinate plane, with the scale and the error range written on it.
std::string plotSvg(const EvalResult& r, const PlotData& d) {
  const int ax = d.ax, ay = d.ay;
  double min_x = 1e300, max_x = -1e300, min_y = 1e300, max_y = -1e300;
  for (const Trajectory* t : {&r.ref_matched, &r.est_aligned})
    for (const SE3& T : t->T_world_cam) {
      const Vec3& p = T.translation();
      min_x = std::min(min_x, p[ax]), max_x = std::max(max_x, p[ax]);
      min_y = std::min(min_y, p[ay]), max_y = std::max(max_y, p[ay]);
    }
  const double W = 800, H = 800, margin = 40;
  const double span = std::max({max_x - min_x, max_y - min_y, 1e-9});
  const double k = (W - 2 * margin) / span;
  const auto X = [&](const Vec3& p) { return margin + (p[ax] - min_x) * k; };
  const auto Y = [&](const Vec3& p) { return H - margin - (p[ay] - min_y) * k; };  // up is +axis
  std::string svg = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
      W, H);
  svg += "<polyline id=\"reference\" fill=\"none\" stroke=\"#888\" stroke-width=\"2\" points=\"";
  for (const SE3& T : r.ref_matched.T_world_cam)
    svg += fmt::format("{:.2f},{:.2f} ", X(T.translation()), Y(T.translation()));
  svg += "\"/>\n<g id=\"estimate\" stroke-width=\"2\">\n";
  const double emax = r.ape.stats.count ? std::max(r.ape.stats.max, 1e-300) : 1.0;
  for (size_t i = 1; i < r.est_aligned.size(); ++i) {
    const Vec3& a = r.est_aligned.T_world_cam[i - 1].translation();
    const Vec3& b = r.est_aligned.T_world_cam[i].translation();
    const double u = i < r.ape.errors.size() ? std::clamp(r.ape.errors[i] / emax, 0.0, 1.0) : 0.0;
    svg += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"rgb({},{},{})\"/>\n",
                       X(a), Y(a), X(b), Y(b), static_cast<int>(255 * u), 0, static_cast<int>(255 * (1 - u)));
  }
  svg += "</g>\n<g id=\"loops\" stroke=\"#28aa28\" stroke-width=\"1\">\n";
  for (const auto& [a, b] : d.loops)
    svg += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\"/>\n", X(a), Y(a), X(b), Y(b));
  svg += "</g>\n";
  const char* names = "xyz";
  svg += fmt::format(
      "<text x=\"{}\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">{} plane, {} m across; grey: "
      "reference; estimate coloured by APE ({}), blue 0 to red {:.4g}</text>\n",
      margin, std::string{names[ax], names[ay]}, fmt::format("{:.4g}", span), r.ape.unit, r.ape.stats.max);
  svg += "</svg>\n";
  return svg;
}

std::string lowerExtension(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

/// Resolves the reference/estimate paths and the options into the evo-style ones.
void resolveArgs(EvalCliArgs& a) {
  // --gt/--est or the positionals; "--gt G E" puts E in the first positional slot
  std::vector<std::string> pos;
  for (const std::string* p : {&a.ref_pos, &a.est_pos})
    if (!p->empty()) pos.push_back(*p);
  a.ref_path = a.gt, a.est_path = a.est;
  for (std::string* slot : {&a.ref_path, &a.est_path})
    if (slot->empty() && !pos.empty()) *slot = pos.front(), pos.erase(pos.begin());
  if (!pos.empty())
    throw InputError("eval: too many trajectories: give the reference as --gt (or first) and the estimate as --est (or second)");
  if (a.ref_path.empty()) throw InputError("eval: no reference given (--gt FILE_OR_DATASET or the first argument)");
  if (a.est_path.empty()) throw InputError("eval: no estimate given (--est FILE or the second argument)");

  // alignment: --align MODE, or evo's -a/-s; the form (--gt/--est) defaults to sim3
  const bool named_form = !a.gt.empty() || !a.est.empty();
  if (!a.align_mode.empty()) {
    if (a.flag_a || a.options.correct_scale)
      throw InputError("--align '" + a.align_mode + "' and -a/-s both given: use one of them");
    if (a.align_mode == "sim3") a.options.align = a.options.correct_scale = true;
    else if (a.align_mode == "se3") a.options.align = true, a.options.correct_scale = false;
    else if (a.align_mode == "none") a.options.align = a.options.correct_scale = false;
    else throw InputError("--align '" + a.align_mode + "': expected sim3, se3 or none");
  } else if (a.flag_a) {
    a.options.align = true;
  } else if (named_form && !a.options.correct_scale && !a.options.align_origin) {
    a.options.align = a.options.correct_scale = true;  // sim3: a monocular estimate has no scale
  }

  if (!a.rpe_unit.empty()) {
    std::string u;
    if (a.rpe_unit == "frames" || a.rpe_unit == "f") u = "f";
    else if (a.rpe_unit == "m") u = "m";
    else if (a.rpe_unit == "d" || a.rpe_unit == "deg") u = "d";
    else if (a.rpe_unit == "r" || a.rpe_unit == "rad") u = "r";
    else throw InputError("--rpe-unit '" + a.rpe_unit + "': expected frames or m");
    if (a.delta_unit_given && u != a.options.delta_unit)
      throw InputError("--rpe-unit '" + a.rpe_unit + "' contradicts --delta-unit '" + a.options.delta_unit + "'");
    a.options.delta_unit = u;
  }
  if (a.camera != 0 && a.camera != 1) throw InputError(fmt::format("--camera {}: expected 0 or 1", a.camera));
  if (!a.tracking.empty() && !a.per_segment && !a.silent) throw InputError("eval: --tracking is read by --per-segment and --silent: give one of them");
  a.silent_options.check();
  if (!a.loops_file.empty() && a.plot_out.empty()) throw InputError("eval: --loops draws on the top view: it needs --plot FILE");
  if (!a.plot_out.empty()) {
    const std::string e = lowerExtension(a.plot_out);
    if (e != ".svg" && e != ".png" && e != ".jpg" && e != ".jpeg" && e != ".bmp")
      throw InputError(a.plot_out, "--plot: expected a .png or .svg file name");
  }
  (void)plotAxes(a.plot_plane, {}, {});  // throws for a bad plane name
}

int runEval(EvalCliArgs a) {
  resolveArgs(a);
  EvalOptions options = a.options;
  if (!a.config.empty()) {
    // The file holds an `eval:` mapping or the options themselves; its values override the flags.
    nlohmann::json j = loadYamlFile(a.config);
    if (j.is_object() && j.contains("eval")) j = j.at("eval");
    try {
      optionsFromJson(j, options);
    } catch (const InputError& e) {
      throw InputError(a.config, e.what());
    }
  }
  options.check();
  if (a.metric != "ape" && a.metric != "rpe" && a.metric != "both")
    throw InputError("--metric '" + a.metric + "': expected ape, rpe or both");

  TrajectoryReadOptions read_options;
  read_options.allow_duplicate_timestamps = !a.strict_stamps;
  const Trajectory ref = [&] {
    if (!std::filesystem::is_directory(a.ref_path))
      return readTrajectory(a.ref_path, parseTrajectoryFormat(a.ref_format), read_options);
    if (a.ref_format != "auto")
      throw InputError(a.ref_path, "--gt-format '" + a.ref_format + "' applies to trajectory files, not to a dataset folder");
    return readDatasetGroundTruth(a.ref_path, a.camera);
  }();
  const Trajectory est = readTrajectory(a.est_path, parseTrajectoryFormat(a.est_format), read_options);
  for (const auto& [path, traj] : {std::pair{&a.ref_path, &ref}, std::pair{&a.est_path, &est}}) {
    size_t repeated = 0;
    for (size_t i = 1; i < traj->size(); ++i) repeated += traj->t_ns[i] == traj->t_ns[i - 1];
    if (repeated)
      std::fprintf(stderr,
                   "dsmloop: warning: %s: %zu repeated timestamps (accepted as evo does: association uses the "
                   "first pose of equal stamps; --strict-stamps refuses them)\n",
                   path->c_str(), repeated);
  }
  EvalResult r = evaluate(ref, est, options, a.metric != "ape");

  std::string out = fmt::format("reference: {} ({} poses)\nestimate:  {} ({} poses)\nassociated pairs: {}\n",
                                a.ref_path, ref.size(), a.est_path, est.size(), r.association.size());
  const Sim3& S = r.alignment.S_ref_est;
  if (options.align || options.correct_scale || options.align_origin) {
    const Vec3 t = S.translation();
    const Quat q = S.quat();
    out += fmt::format("alignment S_ref_est: scale {:.9g}, t [{:.6f} {:.6f} {:.6f}], q_xyzw [{:.6f} {:.6f} {:.6f} {:.6f}]\n",
                       S.scale(), t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
    if (r.alignment.degenerate)
      out += "warning: the associated positions are collinear: the alignment's rotation about that line is arbitrary\n";
  }
  if (a.metric != "rpe") out += "\n" + statsText(r.ape);
  if (a.metric != "ape") out += "\n" + statsText(r.rpe);
  std::optional<PerSegmentResult> per_segment;
  std::optional<SilentFailureResult> silent;
  if (a.per_segment || a.silent) {
    const std::string log_path = trackingLogPath(a, a.per_segment);
    const std::vector<TrackedFrame> log = log_path.empty() ? std::vector<TrackedFrame>{} : readTrackingLog(log_path);
    if (!log_path.empty()) out += "tracking log: " + log_path + "\n";
    if (a.per_segment) {
      per_segment = evaluatePerSegment(ref, est, segmentsOfPoses(est, log, options.max_diff_s), options);
      out += perSegmentText(*per_segment);
    }
    if (a.silent) {
      silent = countSilentFailures(ref, est, log, options, a.silent_options);
      out += silentText(*silent, a.silent_options, !log.empty());
    }
  }
  // with --json alone stdout carries only the JSON object: the report goes to stderr
  std::fputs(out.c_str(), a.json_stdout ? stderr : stdout);
  std::fflush(a.json_stdout ? stderr : stdout);

  if (!a.json_out.empty()) {
    nlohmann::json j;
    j["reference"] = a.ref_path;
    j["estimate"] = a.est_path;
    j["reference_poses"] = ref.size();
    j["estimate_poses"] = est.size();
    j["associated_pairs"] = r.association.size();
    j["options"] = optionsToJson(options);
    j["alignment"] = {{"scale", S.scale()},
                      {"translation", {S.translation().x(), S.translation().y(), S.translation().z()}},
                      {"quaternion_xyzw", {S.quat().x(), S.quat().y(), S.quat().z(), S.quat().w()}},
                      {"degenerate", r.alignment.degenerate}};
    if (a.metric != "rpe") j["ape"] = statsJson(r.ape);
    if (a.metric != "ape") j["rpe"] = statsJson(r.rpe);
    if (per_segment) j["per_segment"] = perSegmentJson(*per_segment);
    if (silent) j["silent_failures"] = silentFailuresJson(*silent, a.silent_options);
    writeText(a.json_out, j.dump(2) + "\n");
  }
  if (!a.aligned_out.empty()) writeTrajectory(a.aligned_out, r.est_aligned, TrajectoryFormat::Tum);
  if (!a.errors_out.empty()) writeText(a.errors_out, errorsCsv(r.ape, r.rpe));
  if (!a.plot_out.empty()) {
    PlotData d = preparePlot(r, a.plot_plane);
    if (!a.loops_file.empty()) addLoopEdges(d, r, readAcceptedLoops(a.loops_file));
    if (lowerExtension(a.plot_out) == ".svg") writeText(a.plot_out, plotSvg(r, d));
    else writePlotPng(a.plot_out, d);
  }
  if (a.json_stdout) {
    nlohmann::json j = nlohmann::json::object();
    if (a.metric != "rpe") j["ape"] = summaryJson(r.ape, S.scale());
    if (a.metric != "ape") {
      j["rpe"] = summaryJson(r.rpe, S.scale());
      j["rpe"]["delta"] = options.delta;
      j["rpe"]["delta_unit"] = options.delta_unit == "f" ? "frames" : options.delta_unit;
    }
    if (per_segment)
      j["per_segment"] = {{"weighted_rmse", per_segment->weighted_rmse}, {"segments", per_segment->segments.size()},
                          {"poses_scored", per_segment->poses_scored}};
    if (silent) j["silent_failures"] = {{"failures", silent->failures.size()}, {"checked", silent->checked}};
    std::fputs((j.dump() + "\n").c_str(), stdout);
    std::fflush(stdout);
  }
  return kExitOk;
}

const bool registered = registerCommand("eval", [](CLI::App& root, int& exit_code) {
  auto args = std::make_shared<EvalCliArgs>();
  CLI::App* cmd = root.add_subcommand(
      "eval",
      "Absolute (APE) and relative (RPE) pose error of an estimated trajectory against a reference, "
      "computed as evo_ape/evo_rpe do. Formats: TUM, EuRoC CSV, KITTI (auto-detected).\n"
      "  dsmloop eval --gt FILE_OR_DATASET --est FILE [--align sim3|se3|none] [--json] [--plot F.png]\n"
      "  dsmloop eval REF EST [-a] [-s] [--json FILE]   (evo style: no alignment unless -a/-s)");
  cmd->add_option("reference", args->ref_pos, "reference (ground truth) trajectory file (or use --gt)");
  cmd->add_option("estimate", args->est_pos, "estimated trajectory file (or use --est)");
  cmd->add_option("--gt", args->gt, "reference: a trajectory file or a dataset folder (its ground truth)");
  cmd->add_option("--est", args->est, "estimated trajectory file");
  cmd->add_option("--gt-format,--ref-format", args->ref_format, "tum|euroc|kitti|auto")->capture_default_str();
  cmd->add_option("--est-format", args->est_format, "tum|euroc|kitti|auto")->capture_default_str();
  cmd->add_option("--camera", args->camera, "with a dataset folder as --gt: the camera that was run (0|1)")
      ->capture_default_str();
  cmd->add_option("--metric", args->metric, "ape|rpe|both")->capture_default_str();
  cmd->add_option("--align", args->align_mode,
                  "sim3|se3|none: Umeyama alignment of the estimate (default with --gt/--est: sim3; "
                  "with positional files: none unless -a/-s)");
  cmd->add_flag("-a", args->flag_a, "evo's -a: Umeyama SE(3) alignment (with -s: Sim(3))");
  cmd->add_flag("-s,--correct-scale", args->options.correct_scale, "correct the scale (alone: scale only)");
  cmd->add_flag("--align-origin", args->options.align_origin, "align the first poses");
  cmd->add_option("--n-to-align", args->options.n_to_align, "use the first N pairs for alignment (-1: all)")
      ->capture_default_str();
  cmd->add_option("-r,--pose-relation", args->options.pose_relation,
                  "trans_part|angle_deg|angle_rad|rot_part|full")
      ->capture_default_str();
  cmd->add_option("--max-dt,--t-max-diff", args->options.max_diff_s, "max. timestamp difference for association [s]")
      ->capture_default_str();
  cmd->add_option("--t-offset", args->options.offset_s, "offset added to the estimate's timestamps [s]")
      ->capture_default_str();
  cmd->add_option("--rpe-delta,--delta", args->options.delta, "RPE pair distance (in --rpe-unit)")->capture_default_str();
  cmd->add_option("--rpe-unit", args->rpe_unit, "frames|m: RPE pair distance in frames or metres of travelled path");
  cmd->add_option("--delta-unit", args->options.delta_unit, "f (frames), m (metres of travelled path), d/r (degrees/radians of rotation)")
      ->capture_default_str();
  cmd->add_option("--rel-delta-tol", args->options.rel_delta_tol,
                  "RPE in m/d/r with --all-pairs: relative tolerance of the pair distance")
      ->capture_default_str();
  cmd->add_flag("--pairs-from-reference", args->options.pairs_from_reference,
                "RPE in m/d/r: measure the pair distance on the reference, not the estimate");
  cmd->add_option("--project-to-plane", args->options.project_to_plane,
                  "xy|xz|yz: flatten both trajectories into a plane after alignment");
  cmd->add_flag("--all-pairs", args->options.all_pairs, "RPE: use all pairs, not only consecutive ones");
  cmd->add_flag("--strict-stamps", args->strict_stamps,
                "refuse files with repeated timestamps (by default they are accepted with a warning, as evo does)");
  cmd->add_flag("--per-segment", args->per_segment,
                "also align each map segment of a dsmloop run on its own (segments from its tracking.csv) and report "
                "each segment's APE and their frame-weighted mean");
  cmd->add_flag("--silent", args->silent,
                "count silent failures: poses wrong over the last --silent-window frames while tracking reported no "
                "loss (rule: docs/eval.md, \"Evaluating a run that lost tracking\"); uses the run's tracking.csv when there is one");
  cmd->add_option("--silent-window", args->silent_options.window, "with --silent: frames back the relative pose is measured over")
      ->capture_default_str();
  cmd->add_option("--tracking", args->tracking, "the run's tracking.csv (default: the one beside the estimate)");
  cmd->add_option("--config", args->config, "YAML file with eval options (its values override the flags)");
  CLI::Option* json = cmd->add_option("--json", args->json_out,
                                      "without a value: print only the JSON object {ape, rpe} on stdout (the "
                                      "report goes to stderr); with FILE: write the full results there")
                          ->expected(0, 1);
  cmd->add_option("--json-file", args->json_file, "write the full results as JSON to FILE");
  cmd->add_option("--save-aligned", args->aligned_out, "write the associated, aligned estimate (TUM)");
  cmd->add_option("--save-errors", args->errors_out, "write the per-pose errors (CSV)");
  cmd->add_option("--loops", args->loops_file, "with --plot: draw the accepted loops of this loops.csv (dsmloop run's output) on the top view");
  cmd->add_option("--plot", args->plot_out,
                  "FILE.png: top view, x/y/z and APE over time; FILE.svg: top view coloured by APE");
  cmd->add_option("--plot-plane", args->plot_plane, "auto|xy|xz|yz: the top view's plane (auto: the two axes of largest extent)")
      ->capture_default_str();
  CLI::Option* delta_unit = cmd->get_option("--delta-unit");
  cmd->callback([args, json, delta_unit, &exit_code]() {
    EvalCliArgs a = *args;
    // `--json` without a value leaves json_out empty; `--json FILE` is the older form of --json-file
    a.json_stdout = json->count() > 0 && a.json_out.empty();
    if (!a.json_file.empty()) {
      if (!a.json_out.empty() && a.json_out != a.json_file)
        throw InputError("--json " + a.json_out + " and --json-file " + a.json_file + ": give one file");
      a.json_out = a.json_file;
    }
    a.delta_unit_given = delta_unit->count() > 0;
    exit_code = runEval(a);
  });
});

}  // namespace
}  // namespace dsmloop::app
