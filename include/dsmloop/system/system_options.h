#pragma once
// The System's options (one struct per component inside, loaded from the `system:` YAML section)
// and its counters (SystemStats: written by the tracking side, the place counters by the mapping
// side).
#include <string>

#include "dsmloop/frontend/epipolar.h"
#include "dsmloop/frontend/initializer.h"
#include "dsmloop/frontend/point_selector.h"
#include "dsmloop/frontend/tracker.h"
#include "dsmloop/mapping/photometric_ba.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/loop/loop_closer.h"
#include "dsmloop/place/database.h"
#include "dsmloop/system/keyframe_rule.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct SystemOptions {
  TrackerOptions tracker;
  PointSelectorOptions selector;
  BundleAdjustmentOptions ba;
  InitializerOptions init;
  KeyframeOptions keyframe;
  EpipolarOptions epipolar;
  int window_size = 7;              ///< keyframes in the active window
  int fixed_keyframes = 1;          ///< oldest window keyframes held fixed in the BA (gauge)
  double window_min_visible = 0.05; ///< a keyframe leaves the window when less of it is visible in the newest
  int covisible_keyframes = 2;      ///< older keyframes of the map added to the window when covisible (LMCW)
  double covisible_min_ratio = 0.3; ///< share of an old keyframe's points seen by the newest one
  /// How the covisible keyframes are chosen among those that pass covisible_min_ratio: "share"
  /// (the largest share of their points in the newest keyframe's view) or "distance" (DSM: those
  /// that fill the regions of the newest keyframe the temporal window leaves empty, by a distance
  /// map over the projected points; mapping/covisible_selection.h).
  std::string covisible_selection = "share";
  int anchor_keyframes = 3;         ///< newest keyframes that left the window added to the BA as fixed targets (scale anchor)
  int active_points = 2000;         ///< active points wanted in the window
  double activate_max_rel_interval = 0.5;  ///< activate a candidate when (max-min)/idepth < this
  int activate_min_traces = 2;      ///< ... and it has been found in at least this many keyframes
  int backfill_frames = 300;        ///< frames of failed initialisation attempts kept to be tracked backwards afterwards
  /// After a tracking loss, the next frames are also tried against the lost reference keyframe
  /// (last pose, and the last motion continued over the missed frames); a fit confirmed by the
  /// next frame resumes the old map instead of starting a new segment. 0: off.
  int relocalise_frames = 60;
  /// A frame whose best fit has an RMSE above this times the recent frames' is tried with larger
  /// motions and, failing those, called lost instead of tracked at a wrong pose. 0: off.
  double tracker_max_rmse_growth = 2.0;
  /// A fit whose inliers are fewer than this share of the reference points still in view is
  /// tried again from more starts (rotations around the constant-velocity guess, larger
  /// motions); the fit explaining the most points is kept. 0: off.
  double tracker_min_explained = 0.8;
  /// The frames of a segment's first keyframes are tracked against a young map (depths from
  /// little parallax). When the segment has made this many keyframes, those frames are tracked
  /// again, each from its pose, against its reference keyframe with the map grown since
  /// (FrameTracker::retrackYoungFrames). 0: off.
  int retrack_young_keyframes = 8;
  int dormant_after = 5;            ///< release a keyframe's pyramid after this many keyframes outside every BA (0: never)
  bool mapping_thread = true;       ///< map in a second thread (false: deterministic, in the caller's thread)
  /// Threaded mode only: the mapping thread waits this long before each keyframe job (a slow
  /// machine's or a loaded machine's mapper, for tests and timing benchmarks). 0: none.
  double mapper_delay_ms = 0;
  bool corners = true;              ///< FAST corners in the point selection
  CornerOptions corner;             ///< (corner.cell_px is set to the selection grid)
  std::string vocabulary;           ///< BoW vocabulary file; "" = the shipped default, "none" = no place recognition
  PlaceQueryOptions place;          ///< keyframe database queries
  LoopClosingOptions loop;          ///< loop closing (needs the vocabulary); loop.enabled: --loop on|off
  int seed = 42;

  template <class V>
  void visit(V& v) {
    v("tracker", tracker); v("selector", selector); v("ba", ba); v("init", init); v("keyframe", keyframe); v("epipolar", epipolar);
    v("window_size", window_size); v("window_min_visible", window_min_visible); v("fixed_keyframes", fixed_keyframes); v("covisible_keyframes", covisible_keyframes);
    v("covisible_min_ratio", covisible_min_ratio); v("covisible_selection", covisible_selection); v("anchor_keyframes", anchor_keyframes); v("active_points", active_points);
    v("activate_max_rel_interval", activate_max_rel_interval); v("activate_min_traces", activate_min_traces); v("backfill_frames", backfill_frames); v("relocalise_frames", relocalise_frames); v("tracker_max_rmse_growth", tracker_max_rmse_growth); v("tracker_min_explained", tracker_min_explained); v("retrack_young_keyframes", retrack_young_keyframes); v("dormant_after", dormant_after); v("mapping_thread", mapping_thread); v("mapper_delay_ms", mapper_delay_ms); v("corners", corners); v("corner", corner);
    v("vocabulary", vocabulary); v("place", place); v("loop", loop); v("seed", seed);
  }
  void check() const {
    tracker.check(); selector.check(); corner.check(); place.check(); loop.check(); ba.check(); init.check(); keyframe.check(); epipolar.check();
    requireOption(window_size >= 2 && window_size <= 30, "window_size", "must be in [2, 30]");
    requireOption(fixed_keyframes >= 1 && fixed_keyframes < window_size, "fixed_keyframes", "must be in [1, window_size)");
    requireOption(window_min_visible >= 0 && window_min_visible < 1, "window_min_visible", "must be in [0, 1)");
    requireOption(covisible_keyframes >= 0, "covisible_keyframes", "must be >= 0");
    requireOption(anchor_keyframes >= 0, "anchor_keyframes", "must be >= 0");
    requireOption(covisible_min_ratio > 0 && covisible_min_ratio <= 1, "covisible_min_ratio", "must be in (0, 1]");
    requireOption(covisible_selection == "share" || covisible_selection == "distance", "covisible_selection", "must be share or distance");
    requireOption(dormant_after >= 0, "dormant_after", "must be >= 0");
    requireOption(mapper_delay_ms >= 0 && mapper_delay_ms <= 10000, "mapper_delay_ms", "must be in [0, 10000]");
    requireOption(backfill_frames >= 0, "backfill_frames", "must be >= 0");
    requireOption(relocalise_frames >= 0, "relocalise_frames", "must be >= 0");
    requireOption(retrack_young_keyframes == 0 || retrack_young_keyframes >= 3, "retrack_young_keyframes", "must be 0 (off) or >= 3");
    requireOption(tracker_max_rmse_growth == 0 || tracker_max_rmse_growth >= 1, "tracker_max_rmse_growth", "must be 0 (off) or >= 1");
    requireOption(tracker_min_explained >= 0 && tracker_min_explained <= 1, "tracker_min_explained", "must be in [0, 1]");
    requireOption(active_points >= 100, "active_points", "must be >= 100");
    requireOption(activate_max_rel_interval > 0, "activate_max_rel_interval", "must be > 0");
    requireOption(activate_min_traces >= 1, "activate_min_traces", "must be >= 1");
  }
};

/// Counters of a run. The tracking side (FrameTracker) writes all of them but the place
/// counters, which the mapping side (WindowMapper::addToPlaceDatabase) writes.
struct SystemStats {
  int frames = 0, frames_tracked = 0, lost = 0, initialisations = 0, skipped = 0;
  int relocalisations = 0;  ///< losses ended by resuming the old map (no new segment)
  int place_queries = 0, place_candidates = 0;
  int init_attempts = 0;         ///< initialisation attempts started (restarts included)
  InitFailure init_failure = InitFailure::None;  ///< while there is no map: why not (the initialiser's last reason)
};

}  // namespace dsmloop
