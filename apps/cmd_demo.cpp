// dsmloop demo: renders a short synthetic loop sequence with exact ground truth into a temporary
// folder, runs the system on it and prints the trajectory error (with FAST corners in the point
// selection and without them). The main job of the README when no dataset is given.
#include <unistd.h>

#include <cstdio>
#include <filesystem>

#include "commands.h"
#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/system/runner.h"

namespace {
struct DemoArgs {
  int frames = 300;
  std::string scene = "room", trajectory = "circle", keep;
  int seed = 1;
};


const bool registered = dsmloop::app::registerCommand("demo", [](CLI::App& root, int& exit_code) {
  auto a = std::make_shared<DemoArgs>();
  CLI::App* cmd = root.add_subcommand("demo", "Render a synthetic loop sequence, run the system on it and print its error");
  cmd->add_option("--frames", a->frames, "Frames to render")->capture_default_str();
  cmd->add_option("--scene", a->scene, "Scene (see dsmloop synth --list)")->capture_default_str();
  cmd->add_option("--trajectory", a->trajectory, "Trajectory (see dsmloop synth --list)")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Seed of the rendering")->capture_default_str();
  cmd->add_option("--keep", a->keep, "Keep the dataset and the results in this folder");
  cmd->callback([a, &exit_code]() {
    namespace fs = std::filesystem;
    const bool keep = !a->keep.empty();
    const fs::path base = keep ? fs::path(a->keep) : fs::temp_directory_path() / ("dsmloop_demo_" + std::to_string(::getpid()));
    const std::string data = (base / "dataset").string();
    dsmloop::synth::SynthOptions so;
    so.scene.name = a->scene;
    so.trajectory.name = a->trajectory;
    so.frames = a->frames;
    so.seed = a->seed;
    std::printf("dsmloop demo: rendering %d frames of scene '%s', trajectory '%s' into %s\n", a->frames, a->scene.c_str(),
                a->trajectory.c_str(), data.c_str());
    std::fflush(stdout);
    fs::remove_all(data);
    const dsmloop::synth::SynthResult sr = dsmloop::synth::renderDataset(so, data);
    const double len = dsmloop::pathLength(sr.ground_truth);
    std::printf("rendered in %.1f s; path length %.2f m\n\n", sr.wall_s, len);
    std::printf("%-34s %8s %8s %10s %10s %9s %6s\n", "configuration", "tracked", "kfs", "APE [m]", "APE/path", "frames/s", "loops");
    struct Variant {
      const char* label;
      bool corners, loop;
    };
    for (const Variant& v : {Variant{"SLAM: corners + loop closure", true, true}, Variant{"loop closure off (odometry)", true, false},
                             Variant{"loops off, FAST corners off", false, false}}) {
      dsmloop::RunConfig cfg;
      cfg.system.corners = v.corners;
      cfg.system.loop.enabled = v.loop;
      const std::string out = (base / (std::string("run_") + (v.corners ? "corners" : "nocorners") + (v.loop ? "_loop" : ""))).string();
      const dsmloop::RunSummary s = dsmloop::runDataset(data, cfg, out, true);
      const dsmloop::Trajectory est = dsmloop::readTrajectory(out + "/trajectory.txt");
      dsmloop::EvalOptions eo;
      eo.align = true;
      eo.correct_scale = true;
      const dsmloop::EvalResult r = dsmloop::evaluate(sr.ground_truth, est, eo);
      std::printf("%-34s %4zu/%-4zu %7zu %10.4f %9.3f%% %9.1f %6d\n", v.label, s.frames_tracked, s.frames, s.keyframes,
                  r.ape.stats.rmse, 100.0 * r.ape.stats.rmse / len, s.fps, s.loops_accepted);
      std::fflush(stdout);
    }
    std::printf("\n(APE: RMSE of positions after Sim(3) alignment to the exact ground truth.)\n");
    std::printf("(loops: loop closures accepted; the camera passes its start again after one lap.)\n");
    if (keep) std::printf("dataset and results kept in %s\n", base.string().c_str());
    else fs::remove_all(base);
    exit_code = 0;
  });
});
}  // namespace
