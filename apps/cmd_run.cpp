// dsmloop run DATASET: tracks every frame, builds the map, writes the results into --out.
#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>

#include "commands.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/system/runner.h"
#include "dsmloop/util/interrupt.h"
#include "dsmloop/util/options_io.h"
#include "dsmloop/view/live_view.h"

#include <chrono>
#include <memory>
#include <thread>

namespace {
/// --save-map: the map file, written after the run (also after Ctrl-C), before the other outputs.
class MapSaver final : public dsmloop::RunObserver {
 public:
  explicit MapSaver(std::string path) : path_(std::move(path)) {}
  void finished(dsmloop::System& system) override {
    dsmloop::writeMapFile(path_, system);
    spdlog::info("map saved: {} ({} keyframes)", path_, system.map().size());
  }

 private:
  std::string path_;
};

/// Several observers of one run, called in order.
class Observers final : public dsmloop::RunObserver {
 public:
  std::vector<dsmloop::RunObserver*> list;
  void started(dsmloop::System& s, const dsmloop::PinholeCamera& c, const std::string& d) override {
    for (auto* o : list) o->started(s, c, d);
  }
  void frameDone(dsmloop::System& s, size_t n) override {
    for (auto* o : list) o->frameDone(s, n);
  }
  void finished(dsmloop::System& s) override {
    for (auto* o : list) o->finished(s);
  }
};

struct RunArgs {
  std::string dataset, out = "out", config, format, calib, corners, vocab, loop, robust;
  int camera = 0, start = 0, end = -1, max_frames = -1, seed = -1, threads = -1;
  bool reverse = false, realtime = false, print_config = false, no_progress = false;
  bool view = false, view_wait = false;
  std::string save_map, load_map;
  bool localise_only = false;
  int view_port = 8080;
  std::string view_host = "127.0.0.1";
};

const bool registered = dsmloop::app::registerCommand("run", [](CLI::App& root, int& exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = root.add_subcommand("run", "Run the SLAM system on a dataset and write trajectory, keyframes, map and run.json");
  cmd->add_option("dataset", args->dataset, "Dataset folder (EuRoC/ASL, TUM monoVO, TUM RGB-D, KITTI, image folder) or video file");
  cmd->add_option("--out", args->out, "Output folder")->capture_default_str();
  cmd->add_option("--camera", args->camera, "Camera 0 (left) or 1 (right)")->check(CLI::Range(0, 1));
  cmd->add_flag("--reverse", args->reverse, "Play the sequence backwards");
  cmd->add_option("--start", args->start, "First frame index");
  cmd->add_option("--end", args->end, "One past the last frame index");
  cmd->add_option("--max-frames", args->max_frames, "Process at most N frames");
  cmd->add_option("--format", args->format, "Force the dataset format (euroc|tumvo|tumrgbd|kitti|folder|video)");
  cmd->add_option("--calib", args->calib, "Calibration YAML for image folders and videos");
  cmd->add_option("--config", args->config, "YAML configuration file (see --print-config)");
  cmd->add_option("--seed", args->seed, "Random seed");
  cmd->add_option("--threads", args->threads, "Worker threads of the parallel parts (0: one per core; same results in the deterministic mode)")
      ->check(CLI::Range(0, 256));
  cmd->add_option("--loop", args->loop, "Loop closure: on|off (default on; needs the vocabulary)")->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--corners", args->corners, "FAST corners in the point selection: on|off")->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--robust", args->robust, "Robust model of the photometric residuals in tracking and BA: huber|tdist (sets tracker.robust and ba.robust)")
      ->check(CLI::IsMember({"huber", "tdist"}));
  cmd->add_option("--vocab", args->vocab, "Bag-of-words vocabulary (default: the shipped data/vocab/default.dsmvoc; 'none': off)");
  cmd->add_flag("--realtime", args->realtime, "Feed frames at the sequence's rate, dropping frames that arrive while busy");
  cmd->add_flag("--print-config", args->print_config, "Print the configuration and exit");
  cmd->add_flag("--no-progress", args->no_progress, "No progress line");
  cmd->add_flag("--view", args->view, "Show the map live in a browser: serves the viewer on localhost and prints its address (docs/view.md)");
  cmd->add_option("--view-port", args->view_port, "Port of --view (0: any free one)")->capture_default_str()->check(CLI::Range(0, 65535));
  cmd->add_option("--view-host", args->view_host, "Address --view listens on")->capture_default_str();
  cmd->add_flag("--view-wait", args->view_wait, "With --view: keep serving the final map after the run until Ctrl-C");
  cmd->add_option("--save-map", args->save_map, "Write the whole map to this file after the run (docs/run.md, \"Map files\")");
  cmd->add_option("--load-map", args->load_map,
                  "Start from this map file: the run is placed in it by place recognition, tracks against it and extends it (docs/run.md)");
  cmd->add_flag("--localise-only", args->localise_only, "With --load-map: localise in the map without changing it");
  cmd->callback([args, &exit_code]() {
    dsmloop::RunConfig cfg;
    if (!args->config.empty()) dsmloop::loadOptionsFile(args->config, cfg);
    if (!args->format.empty()) cfg.dataset.format = args->format;
    if (!args->calib.empty()) cfg.dataset.calib = args->calib;
    cfg.dataset.camera = args->camera;
    cfg.dataset.reverse = cfg.dataset.reverse || args->reverse;
    if (args->start != 0) cfg.dataset.start = args->start;
    if (args->end != -1) cfg.dataset.end = args->end;
    if (args->max_frames != -1) cfg.dataset.max_frames = args->max_frames;
    if (args->seed >= 0) cfg.system.seed = args->seed;
    if (args->threads >= 0) cfg.threads = args->threads;
    if (!args->corners.empty()) cfg.system.corners = args->corners == "on";
    if (!args->loop.empty()) cfg.system.loop.enabled = args->loop == "on";
    if (!args->robust.empty()) cfg.system.tracker.robust = cfg.system.ba.robust = args->robust;
    if (!args->vocab.empty()) cfg.system.vocabulary = args->vocab;
    cfg.realtime = cfg.realtime || args->realtime;
    if (!args->load_map.empty()) cfg.load_map = args->load_map;
    cfg.localise_only = cfg.localise_only || args->localise_only;
    cfg.check();
    if (cfg.localise_only && !args->save_map.empty())
      throw dsmloop::InputError("run: --save-map with --localise-only: the loaded map is not changed, there is no new map to save");
    if (args->print_config) {
      std::printf("%s", dsmloop::jsonToYaml(dsmloop::optionsToJson(cfg)).c_str());
      exit_code = 0;
      return;
    }
    if (args->dataset.empty()) throw dsmloop::InputError("run: a DATASET argument is required");
    // Loop closure asked for by name (as the bench's dsm-loop preset does) is not quietly left
    // out: without a vocabulary the run is refused (by default it only warns and runs without).
    if (args->loop == "on") {
      if (cfg.system.vocabulary == "none")
        throw dsmloop::InputError("run: --loop on needs place recognition, and --vocab none turns it off");
      if (cfg.system.vocabulary.empty()) {
        try {
          (void)dsmloop::defaultVocabularyPath();
        } catch (const dsmloop::InputError& e) {
          throw dsmloop::InputError(std::string("run: --loop on: ") + e.what());
        }
      }
    }
    std::unique_ptr<dsmloop::view::LiveView> live;
    if (args->view) {
      dsmloop::view::LiveViewOptions vo;
      vo.server.port = args->view_port;
      vo.server.host = args->view_host;
      live = std::make_unique<dsmloop::view::LiveView>(vo);  // binds now: a busy port fails before any work
      spdlog::info("view: serving the live map on {}", live->address());
    }
    Observers observers;
    std::unique_ptr<MapSaver> saver;
    if (!args->save_map.empty()) {
      saver = std::make_unique<MapSaver>(args->save_map);
      observers.list.push_back(saver.get());
    }
    if (live) observers.list.push_back(live.get());
    dsmloop::RunSummary s;
    {
      const dsmloop::InterruptScope interrupts;  // Ctrl-C / SIGTERM: stop, write what exists, exit 128 + signal
      s = dsmloop::runDataset(args->dataset, cfg, args->out, !args->no_progress, observers.list.empty() ? nullptr : &observers);
    }
    std::printf("frames %zu, tracked %zu, keyframes %zu, points %zu, lost %d, skipped %d, loops %d, %.1f frames/s\n", s.frames,
                s.frames_tracked, s.keyframes, s.points, s.lost, s.skipped, s.loops_accepted, s.fps);
    if (std::abs(s.focalScale() - 1.0) > 1e-4)
      std::printf("focal lengths refined by the map: x%.4f (fx %.2f, given %.2f)\n", s.focalScale(), s.fx_refined, s.fx_given);
    if (s.frames_tracked == 0)
      std::printf("not initialised in %zu frames: %s%s\n", s.frames, dsmloop::toString(s.init_failure),
                  dsmloop::needsTranslation(s.init_failure) ? " (the camera must move sideways or forwards, not only turn, for a first map)" : "");
    else if (!s.initialised)
      std::printf("no map at the end of the sequence (%s; re-initialisation: %s)\n", s.lost ? "tracking was lost" : "not initialised",
                  dsmloop::toString(s.init_failure));
    if (s.map_keyframes > 0) {
      if (s.localised)
        std::printf("localised in the map (%d keyframes) after %zu frames (%.2f s of the sequence, %.2f s of wall time); %zu of %zu tracked frames in the map's frame\n",
                    s.map_keyframes, s.first_localised_frames, s.first_localised_seq_s, s.first_localised_wall_s, s.frames_in_map_frame,
                    s.frames_tracked);
      else
        std::printf("never localised in the map (%d keyframes): the trajectory is in a frame of its own\n", s.map_keyframes);
    }
    if (s.has_ape) std::printf("APE (Sim3-aligned) against the dataset's ground truth: rmse %.4f m over %zu poses\n", s.ape_rmse, s.ape_n);
    if (s.has_ape && s.segments_scored > 1)
      std::printf("APE per map segment (each aligned on its own): %.4f m, frame-weighted over %d segments\n", s.ape_per_segment,
                  s.segments_scored);
    if (s.has_ape && s.silent_checked > 0)
      std::printf("silent failures against the ground truth: %zu of %zu frames (a pose wrong over 10 frames, no loss reported)\n",
                  s.silent_failures, s.silent_checked);
    std::printf("results in %s\n", s.out_dir.c_str());
    if (live) {
      spdlog::info("view: {} scenes published, {} snapshots dropped (one on its way)", live->published(), live->dropped());
      if (args->view_wait && !s.interrupt_signal) {
        std::fflush(stdout);
        spdlog::info("view: the run has ended; its map stays on {} until Ctrl-C", live->address());
        const dsmloop::InterruptScope wait;
        while (!dsmloop::interruptSignal()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
      }
      live.reset();
    }
    exit_code = 0;
    if (s.interrupt_signal) {
      std::printf("interrupted by %s after %zu of %zu frames: the results above are those of the frames processed\n",
                  dsmloop::interruptName(s.interrupt_signal), s.frames_processed, s.frames);
      exit_code = 128 + s.interrupt_signal;
    }
  });
});
}  // namespace
