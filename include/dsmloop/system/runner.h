#pragma once
// Runs the System over a dataset and writes the results: trajectory.txt (TUM, one pose per
// tracked frame, the dataset's timestamps), keyframes.txt, map.ply, run.json and config.yaml.
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "dsmloop/io/dataset.h"
#include "dsmloop/system/system.h"

namespace dsmloop {

struct RunConfig {
  DatasetOptions dataset;
  SystemOptions system;
  bool realtime = false;  ///< feed frames at the sequence's rate; frames that arrive while busy are dropped
  int queue_capacity = 8; ///< frames decoded ahead
  /// Apply the dataset's photometric calibration (TUM monoVO pcalib.txt / vignette.png) when it
  /// has one: tracking then works on the float irradiance G^-1(I) / V(x) instead of I. On by
  /// default (a dataset without calibration files is tracked as it is): on realistic renders
  /// without it the odometry breaks forwards with every frame posed (docs/BENCHMARKS.md,
  /// "Photometric calibration on by default").
  bool photometric = true;
  /// Worker threads of the parallel parts (the BA's linearisation, tracing; TBB), besides the
  /// tracking, mapping and loop threads. 0: one per core. The deterministic mode gives the same
  /// trajectory for every value (tested).
  int threads = 0;
  /// A map file to start from (`--load-map`, system.h System::loadMap): the run is placed in it
  /// and tracks against it. "" : none.
  std::string load_map;
  /// With load_map: the loaded map is not changed (`--localise-only`).
  bool localise_only = false;

  template <class V>
  void visit(V& v) {
    v("dataset", dataset); v("system", system); v("realtime", realtime); v("queue_capacity", queue_capacity);
    v("photometric", photometric); v("threads", threads); v("load_map", load_map); v("localise_only", localise_only);
  }
  void check() const {
    dataset.check();
    system.check();
    requireOption(queue_capacity >= 1, "queue_capacity", "must be >= 1");
    requireOption(threads >= 0 && threads <= 256, "threads", "must be in [0, 256] (0: one per core)");
    requireOption(!localise_only || !load_map.empty(), "localise_only", "needs a map to localise in (load_map, --load-map FILE)");
  }
};

struct RunSummary {
  size_t frames = 0, frames_tracked = 0, keyframes = 0, points = 0;
  size_t frames_processed = 0;  ///< fewer than `frames` when interrupted
  int interrupt_signal = 0;     ///< SIGINT/SIGTERM that stopped the run early (util/interrupt.h), or 0
  int lost = 0, skipped = 0, dropped = 0;
  int relocalisations = 0;  ///< losses after which the old map was resumed
  int loops_accepted = 0;   ///< loop closures in the final map (0 with loops off)
  bool initialised = false;  ///< the run ended with a map to track against
  InitFailure init_failure = InitFailure::None;  ///< otherwise: why not (toString: "not enough parallax", ...)
  double wall_s = 0, fps = 0;
  double fx_given = 0, fx_refined = 0;  ///< focal length as given and as the map ended with it
  double focalScale() const { return fx_given > 0 ? fx_refined / fx_given : 1.0; }
  bool has_ape = false;
  double ape_rmse = 0;   ///< against the dataset's ground truth (Sim(3) aligned), when it has one
  size_t ape_n = 0;
  double ape_per_segment = 0;  ///< frame-weighted mean of the segments' own APEs (eval/segments.h)
  int segments_scored = 0;
  size_t silent_checked = 0, silent_failures = 0;  ///< frames checked, frames wrong without a reported loss
  std::string out_dir;
  // With a loaded map (RunConfig::load_map): the keyframes loaded, whether and when the session was
  // first placed in the map (frames given by then, the newest one's index, wall seconds from the
  // first frame), and the tracked frames whose poses are in the map's frame at the end.
  int map_keyframes = 0;
  bool localised = false;
  size_t first_localised_frames = 0, first_localised_index = 0;
  double first_localised_wall_s = 0, first_localised_seq_s = 0;  ///< wall time; sequence time from the first frame
  size_t frames_in_map_frame = 0;
};

/// Watches a run as it goes (`dsmloop run --view`: view/live_view.h). Every call comes from the
/// run's own thread (the tracking thread), between frames.
class RunObserver {
 public:
  virtual ~RunObserver() = default;
  /// Before the first frame.
  virtual void started(System& system, const PinholeCamera& camera, const std::string& dataset) {}
  /// After each frame given to the system (frames_done counts them, skipped ones included).
  virtual void frameDone(System& system, size_t frames_done) {}
  /// After System::finish(), before the outputs are written.
  virtual void finished(System& system) {}
};

/// Runs on the dataset at `path` and writes into `out_dir` (created). Throws InputError on bad
/// input. Shows a progress line when stdout is a terminal and `progress` is true. Inside an
/// InterruptScope, a SIGINT/SIGTERM stops the run after the current frame: the results so far
/// are written as usual, with `"interrupted": true` in run.json. Every file is written under a
/// temporary name and renamed when complete.
RunSummary runDataset(const std::string& path, const RunConfig& config, const std::string& out_dir,
                      bool progress = true, RunObserver* observer = nullptr);

}  // namespace dsmloop
