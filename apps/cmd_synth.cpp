// dsmloop synth: renders a synthetic sequence with exact ground truth in the EuRoC/ASL layout.
#include <fmt/format.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "commands.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options_io.h"
#include "dsmloop/util/progress.h"

namespace dsmloop::app {
namespace {

namespace fs = std::filesystem;

struct SynthCliArgs {
  std::string scene, trajectory, out, config;
  int frames = 0;
  int64_t seed = 0;
  bool depth = false, list = false, print_config = false, realistic = false, pinhole = false, force = false,
       stereo = false;
  CLI::App* cmd = nullptr;
};

void printList() {
  std::string s = "scenes:\n";
  for (const auto& n : synth::sceneNames()) s += "  " + synth::sceneDescription(n) + "\n";
  s += "trajectories (or a TUM / EuRoC ground-truth file):\n";
  for (const auto& n : synth::trajectoryNames()) s += "  " + synth::trajectoryDescription(n) + "\n";
  std::fputs(s.c_str(), stdout);
}

/// Removes the images of an earlier run (only our own file types, only in our folders).
void clearOldDataset(const fs::path& root) {
  for (const fs::path& dir : {root / "mav0" / "cam0" / "data", root / "mav0" / "cam0" / "depth",
                              root / "mav0" / "cam1" / "data", root / "mav0" / "cam1" / "depth"}) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) continue;
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (e.is_regular_file() && e.path().extension() == ".png") fs::remove(e.path(), ec);
  }
}

int runSynth(const SynthCliArgs& a) {
  if (a.list) {
    printList();
    return kExitOk;
  }
  synth::SynthOptions o;
  if (!a.config.empty()) {
    nlohmann::json j = loadYamlFile(a.config);
    if (j.is_object() && j.contains("synth")) j = j.at("synth");
    try {
      optionsFromJson(j, o);
    } catch (const InputError& e) {
      throw InputError(a.config, e.what());
    }
  }
  // Flags given on the command line override the configuration file.
  if (a.realistic) {
    o.realism.auto_exposure = true;
    o.realism.vignetting = 0.35;
    o.realism.gamma = 1.8;
    o.realism.noise_sigma = 1.5;
    o.realism.motion_blur_samples = 5;
    o.realism.exposure_time_s = 0.01;
  }
  if (a.pinhole) o.camera.distortion.clear();
  if (a.cmd->count("--scene")) o.scene.name = a.scene;
  if (a.cmd->count("--trajectory")) o.trajectory.name = a.trajectory;
  else if (o.trajectory.name == "circle" && (o.scene.name == "corridor" || o.scene.name == "aliasing"))
    o.trajectory.name = "corridor_laps";  // the default trajectory of the ring scenes
  if (a.cmd->count("--frames")) o.frames = a.frames;
  if (a.cmd->count("--seed")) o.seed = a.seed;
  if (a.depth) o.write_depth = true;
  if (a.stereo) o.stereo.enabled = true;
  o.check();
  if (a.print_config) {
    std::fputs(jsonToYaml(optionsToJson(o)).c_str(), stdout);
    return kExitOk;
  }
  if (a.out.empty()) throw InputError("synth: --out DIR is required");
  const fs::path root(a.out);
  std::error_code ec;
  if (fs::exists(root, ec) && !fs::is_directory(root, ec)) throw InputError(a.out, "exists and is not a directory");
  if (fs::exists(root / "mav0", ec)) {
    if (!a.force) throw InputError(a.out, "already holds a dataset (mav0/); pass --force to overwrite it");
    clearOldDataset(root);
  }
  std::unique_ptr<Progress> progress;  // made at the first report: frames 0 is resolved by then
  const synth::SynthResult r = synth::renderDataset(o, a.out, [&](size_t done, size_t total) {
    if (!progress) progress = std::make_unique<Progress>("synth", total);
    progress->update(done);
  });
  if (progress) progress->finish();
  std::printf("wrote %zu frames%s (%dx%d, %.4g Hz) of scene %s, trajectory %s, to %s in %.1f s (%.1f images/s)\n",
              r.frames, r.cameras == 2 ? " x 2 cameras" : "", o.camera.width, o.camera.height, o.camera.rate_hz,
              o.scene.name.c_str(), r.trajectory.c_str(), a.out.c_str(), r.wall_s,
              static_cast<double>(r.frames * static_cast<size_t>(r.cameras)) / std::max(1e-9, r.wall_s));
  std::printf("textures: %s\n", r.texture_source.c_str());
  return kExitOk;
}

const bool registered = registerCommand("synth", [](CLI::App& root, int& exit_code) {
  auto args = std::make_shared<SynthCliArgs>();
  CLI::App* cmd = root.add_subcommand(
      "synth",
      "Render a synthetic sequence with exact ground truth (EuRoC/ASL layout: mav0/cam0/data/*.png, data.csv, "
      "sensor.yaml, mav0/state_groundtruth_estimate0/data.csv, groundtruth_tum.txt, synth_config.yaml).");
  args->cmd = cmd;
  cmd->add_option("--scene", args->scene, "room|corridor|aliasing|hall|street (default room; hall and street are built around a trajectory file)");
  cmd->add_option("--trajectory", args->trajectory,
                  "circle|figure8|excursion|corridor_laps, or a TUM / EuRoC trajectory file (default circle)");
  cmd->add_option("--frames", args->frames, "number of frames (default 200)");
  cmd->add_option("--out", args->out, "output folder");
  cmd->add_option("--seed", args->seed, "seed of textures, scene details and noise (default 1)");
  cmd->add_option("--config", args->config, "YAML file with synth options (see --print-config); flags override it");
  cmd->add_flag("--depth", args->depth, "also write depth maps (mav0/cam0/depth/<t_ns>.png, 16-bit, millimetres)");
  cmd->add_flag("--realistic", args->realistic,
                "auto-exposure, vignetting, gamma response, sensor noise and motion blur");
  cmd->add_flag("--pinhole", args->pinhole, "ideal pinhole camera (no lens distortion)");
  cmd->add_flag("--stereo", args->stereo,
                "also render a second camera into mav0/cam1 (EuRoC's cam1 for a 752x480 camera, else 0.54 m to the right)");
  cmd->add_flag("--force", args->force, "overwrite a dataset already in --out");
  cmd->add_flag("--list", args->list, "list the scenes and trajectories");
  cmd->add_flag("--print-config", args->print_config, "print the options as YAML and exit");
  cmd->callback([args, &exit_code]() { exit_code = runSynth(*args); });
});

}  // namespace
}  // namespace dsmloop::app
