// dsmloop info DATASET: what a dataset reader sees (format, frames, time span, rate, calibration,
// output pinhole camera, photometric calibration, ground truth).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "commands.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/util/error.h"

namespace dsmloop::app {
namespace {

struct InfoArgs {
  std::string path;
  DatasetOptions options;
  bool json = false;
  bool check = false;
};

/// Exact decimal seconds of a nanosecond timestamp.
std::string secondsText(int64_t t_ns) {
  const bool neg = t_ns < 0;
  const uint64_t a = neg ? static_cast<uint64_t>(-(t_ns + 1)) + 1 : static_cast<uint64_t>(t_ns);
  return fmt::format("{}{}.{:09d}", neg ? "-" : "", a / 1000000000ULL, a % 1000000000ULL);
}

int runInfo(const InfoArgs& a) {
  auto ds = openDataset(a.path, a.options);
  const CameraCalibration& c = ds->calibration();
  const Undistorter und(c, ds->undistortOptions());
  const PinholeCamera& out = und.output();
  const size_t n = ds->size();
  const int64_t t_first = ds->timestampNs(0), t_last = ds->timestampNs(n - 1);
  const double span_s = std::abs(nsToSec(t_last - t_first));
  const double rate = n > 1 && span_s > 0 ? (n - 1) / span_s : 0.0;
  size_t with_exposure = 0;
  for (size_t i = 0; i < n; ++i) with_exposure += ds->exposureMs(i).has_value();
  const auto gt = ds->groundTruth();
  const PhotometricCalibration& pc = ds->photometric();
  const Vec3 t_bc = c.T_body_cam.translation();
  // --check: decode every selected image, collect the ones that fail.
  std::vector<std::string> bad;
  if (a.check)
    for (size_t i = 0; i < n; ++i) {
      try {
        ds->loadImage(i);
      } catch (const InputError& e) {
        bad.push_back(e.what());
      }
    }

  if (a.json) {
    nlohmann::json j;
    j["path"] = ds->path();
    j["format"] = ds->format();
    j["camera"] = a.options.camera;
    j["frames"] = n;
    j["reverse"] = a.options.reverse;
    j["first_frame"] = ds->frameName(0);
    j["last_frame"] = ds->frameName(n - 1);
    j["t_first_ns"] = t_first;
    j["t_last_ns"] = t_last;
    j["span_s"] = span_s;
    j["rate_hz"] = rate;
    j["frames_with_exposure"] = with_exposure;
    j["calibration"] = {{"source", c.source},       {"model", toString(c.model)}, {"width", c.width},
                        {"height", c.height},       {"fx", c.fx},                 {"fy", c.fy},
                        {"cx", c.cx},               {"cy", c.cy},                 {"distortion", c.distortion},
                        {"T_body_cam_t", {t_bc.x(), t_bc.y(), t_bc.z()}}};
    j["output_camera"] = {{"width", out.width}, {"height", out.height}, {"fx", out.fx}, {"fy", out.fy},
                          {"cx", out.cx},       {"cy", out.cy},         {"identity", und.isIdentity()}};
    j["photometric"] = {{"inverse_response", !pc.inverse_response.empty()}, {"vignette", !pc.vignette.empty()}};
    if (a.check) j["unreadable_images"] = bad;
    j["ground_truth"] = gt ? nlohmann::json{{"poses", gt->size()}, {"source", ds->groundTruthSource()}}
                           : nlohmann::json(nullptr);
    std::printf("%s\n", j.dump(2).c_str());
    return kExitOk;
  }

  std::string dist;
  for (double d : c.distortion) dist += fmt::format(" {:.8g}", d);
  std::string out_s = fmt::format("dataset:       {}\n", ds->path());
  out_s += fmt::format("format:        {}\n", ds->format());
  out_s += fmt::format("camera:        {}\n", a.options.camera);
  out_s += fmt::format("frames:        {}{}\n", n, a.options.reverse ? " (reversed)" : "");
  out_s += fmt::format("first / last:  {} / {}\n", ds->frameName(0), ds->frameName(n - 1));
  out_s += fmt::format("time span:     {} .. {} s ({:.3f} s)\n", secondsText(t_first), secondsText(t_last), span_s);
  out_s += fmt::format("rate:          {:.3f} Hz\n", rate);
  out_s += fmt::format("exposure:      {}\n", with_exposure ? fmt::format("recorded for {} of {} frames", with_exposure, n)
                                                           : std::string("not recorded"));
  out_s += fmt::format("calibration:   {}\n", c.source);
  out_s += fmt::format("  model:       {}{}\n", toString(c.model), dist.empty() ? "" : " [" + dist.substr(1) + "]");
  out_s += fmt::format("  size:        {}x{}\n", c.width, c.height);
  out_s += fmt::format("  intrinsics:  fx {:.6f} fy {:.6f} cx {:.6f} cy {:.6f}\n", c.fx, c.fy, c.cx, c.cy);
  out_s += fmt::format("  T_body_cam:  t = ({:.6f}, {:.6f}, {:.6f})\n", t_bc.x(), t_bc.y(), t_bc.z());
  out_s += fmt::format("photometric:   {}\n", pc.empty() ? std::string("none")
                                                        : fmt::format("{}{}", pc.inverse_response.empty() ? "" : "inverse response ",
                                                                      pc.vignette.empty() ? "" : "vignette"));
  out_s += fmt::format("output camera: {}x{} fx {:.6f} fy {:.6f} cx {:.6f} cy {:.6f}{}\n", out.width, out.height,
                       out.fx, out.fy, out.cx, out.cy, und.isIdentity() ? " (no undistortion needed)" : " (undistorted)");
  out_s += fmt::format("ground truth:  {}\n", gt ? fmt::format("yes, {} poses ({})", gt->size(), ds->groundTruthSource())
                                                 : std::string("no"));
  if (a.check) {
    out_s += fmt::format("images:        {} of {} readable{}\n", n - bad.size(), n, bad.empty() ? "" : ", unreadable:");
    for (const auto& b : bad) out_s += "  " + b + "\n";
  }
  std::fputs(out_s.c_str(), stdout);
  return kExitOk;
}

const bool registered = registerCommand("info", [](CLI::App& root, int& exit_code) {
  auto args = std::make_shared<InfoArgs>();
  CLI::App* cmd = root.add_subcommand("info", "Show what the reader sees in a dataset (frames, calibration, ground truth)");
  cmd->add_option("dataset", args->path, "dataset folder or video file")->required();
  cmd->add_option("--format", args->options.format, "auto|euroc|tumvo|tumrgbd|kitti|folder|video")
      ->capture_default_str();
  cmd->add_option("--camera", args->options.camera, "0 (left) or 1 (right)")->capture_default_str();
  cmd->add_flag("--reverse", args->options.reverse, "play the sequence backwards");
  cmd->add_option("--start", args->options.start, "first frame (original order)")->capture_default_str();
  cmd->add_option("--end", args->options.end, "one past the last frame; -1 = to the end")->capture_default_str();
  cmd->add_option("--max-frames", args->options.max_frames, "at most this many frames; -1 = all")
      ->capture_default_str();
  cmd->add_option("--calib", args->options.calib, "calibration YAML (folder/video inputs, or to override)");
  cmd->add_option("--fps", args->options.fps, "frame rate for inputs without timestamps (0 = 20 Hz)")
      ->capture_default_str();
  cmd->add_flag("--json", args->json, "print one JSON object instead of text");
  cmd->add_flag("--check", args->check, "decode every selected image and list the unreadable ones");
  cmd->callback([args, &exit_code]() { exit_code = runInfo(*args); });
});

}  // namespace
}  // namespace dsmloop::app
