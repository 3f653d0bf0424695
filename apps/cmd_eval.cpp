// dsmloop eval REF EST: absolute and relative pose error of an estimated trajectory against a
// reference, computed as evo_ape / evo_rpe do (same association, alignment, statistics).
#include <fmt/format.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.h"
#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options_io.h"

namespace dsmloop::app {
namespace {

struct EvalCliArgs {
  std::string ref_path, est_path;
  std::string ref_format = "auto", est_format = "auto";
  std::string metric = "both";
  std::string config;
  std::string json_out, aligned_out, errors_out;
  std::string plot_out, plot_plane = "xy";
  bool strict_stamps = false;
  EvalOptions options;
};

nlohmann::json statsJson(const MetricResult& m) {
  nlohmann::json j;
  j["title"] = m.title;
  j["unit"] = m.unit;
  j["count"] = m.stats.count;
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
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw InputError(path, "cannot open for writing");
  f << text;
  f.close();
  if (!f) throw InputError(path, "write failed");
}

std::string errorsCsv(const MetricResult& ape, const MetricResult& rpe) {
  std::string s = "#metric,timestamp [ns],error [" + ape.unit + "]\n";
  for (const MetricResult* m : {&ape, &rpe})
    for (size_t i = 0; i < m->errors.size(); ++i) s += fmt::format("{},{},{}\n", m->name, m->t_ns[i], m->errors[i]);
  return s;
}

/// An SVG of the reference (grey) and the aligned estimate (coloured by APE, blue = 0 to red = max)
/// seen in a coordinate plane, with the scale and the error range written on it.
std::string plotSvg(const EvalResult& r, const std::string& plane) {
  int ax = 0, ay = 1;
  if (plane == "xz") ay = 2;
  else if (plane == "yz") ax = 1, ay = 2;
  else if (plane != "xy") throw InputError("--plot-plane '" + plane + "': expected xy, xz or yz");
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
  svg += "</g>\n";
  const char* names = "xyz";
  svg += fmt::format(
      "<text x=\"{}\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">{} plane, {} m across; grey: "
      "reference; estimate coloured by APE ({}), blue 0 to red {:.4g}</text>\n",
      margin, std::string{names[ax], names[ay]}, fmt::format("{:.4g}", span), r.ape.unit, r.ape.stats.max);
  svg += "</svg>\n";
  return svg;
}

int runEval(const EvalCliArgs& a) {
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
  if (a.plot_plane != "xy" && a.plot_plane != "xz" && a.plot_plane != "yz")
    throw InputError("--plot-plane '" + a.plot_plane + "': expected xy, xz or yz");

  TrajectoryReadOptions read_options;
  read_options.allow_duplicate_timestamps = !a.strict_stamps;
  const Trajectory ref = readTrajectory(a.ref_path, parseTrajectoryFormat(a.ref_format), read_options);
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
  std::fputs(out.c_str(), stdout);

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
    writeText(a.json_out, j.dump(2) + "\n");
  }
  if (!a.aligned_out.empty()) writeTrajectory(a.aligned_out, r.est_aligned, TrajectoryFormat::Tum);
  if (!a.errors_out.empty()) writeText(a.errors_out, errorsCsv(r.ape, r.rpe));
  if (!a.plot_out.empty()) writeText(a.plot_out, plotSvg(r, a.plot_plane));
  return kExitOk;
}

const bool registered = registerCommand("eval", [](CLI::App& root, int& exit_code) {
  auto args = std::make_shared<EvalCliArgs>();
  CLI::App* cmd = root.add_subcommand(
      "eval",
      "Absolute (APE) and relative (RPE) pose error of an estimated trajectory against a reference, "
      "computed as evo_ape/evo_rpe do. Formats: TUM, EuRoC CSV, KITTI (auto-detected).");
  cmd->add_option("reference", args->ref_path, "reference (ground truth) trajectory file")->required();
  cmd->add_option("estimate", args->est_path, "estimated trajectory file")->required();
  cmd->add_option("--ref-format", args->ref_format, "tum|euroc|kitti|auto")->capture_default_str();
  cmd->add_option("--est-format", args->est_format, "tum|euroc|kitti|auto")->capture_default_str();
  cmd->add_option("--metric", args->metric, "ape|rpe|both")->capture_default_str();
  cmd->add_flag("-a,--align", args->options.align, "Umeyama SE(3) alignment (with -s: Sim(3))");
  cmd->add_flag("-s,--correct-scale", args->options.correct_scale, "correct the scale (alone: scale only)");
  cmd->add_flag("--align-origin", args->options.align_origin, "align the first poses");
  cmd->add_option("--n-to-align", args->options.n_to_align, "use the first N pairs for alignment (-1: all)")
      ->capture_default_str();
  cmd->add_option("-r,--pose-relation", args->options.pose_relation,
                  "trans_part|angle_deg|angle_rad|rot_part|full")
      ->capture_default_str();
  cmd->add_option("--t-max-diff", args->options.max_diff_s, "max. timestamp difference for association [s]")
      ->capture_default_str();
  cmd->add_option("--t-offset", args->options.offset_s, "offset added to the estimate's timestamps [s]")
      ->capture_default_str();
  cmd->add_option("--delta", args->options.delta, "RPE pair distance (in --delta-unit)")->capture_default_str();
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
  cmd->add_option("--config", args->config, "YAML file with eval options (its values override the flags)");
  cmd->add_option("--json", args->json_out, "write the results as JSON");
  cmd->add_option("--save-aligned", args->aligned_out, "write the associated, aligned estimate (TUM)");
  cmd->add_option("--save-errors", args->errors_out, "write the per-pose errors (CSV)");
  cmd->add_option("--plot", args->plot_out, "write an SVG of both trajectories, the estimate coloured by APE");
  cmd->add_option("--plot-plane", args->plot_plane, "xy|xz|yz: the plane of the plot")->capture_default_str();
  cmd->callback([args, &exit_code]() { exit_code = runEval(*args); });
});

}  // namespace
}  // namespace dsmloop::app
