#pragma once
// WindowMapper: the per-keyframe mapping side of the System. For each keyframe job it creates the
// keyframe, traces the window's candidate points into it and activates them, selects its own
// candidates, optimises the Local Map Covisibility Window (temporal window + covisible
// keyframes + anchors) by photometric bundle adjustment, retires keyframes that left the window
// (fixed, candidates dropped, pyramid released when dormant), adds the keyframe to the place
// database, and publishes the next tracking reference (ReferenceUpdate) in the hand-off.
//
// Threads: mapKeyframe() runs in the mapping thread (the caller's in deterministic mode). The
// functions marked "mapper idle" are called from the caller's thread while no job is in flight
// (initialisation, a tracking loss); the hand-off's protocol guarantees that.
#include <algorithm>
#include <functional>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/frontend/initializer.h"
#include "dsmloop/frontend/tracker.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/keyframe_handoff.h"
#include "dsmloop/system/system_options.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

class WindowMapper {
 public:
  /// Called (in the mapping thread) just before each window BA with its keyframes (window,
  /// covisible, anchors) and how many of the last ones host no points in it. The hook may change
  /// the keyframes only if it restores them.
  using BundleAdjustmentHook = std::function<void(const std::vector<Keyframe*>& keyframes, size_t targets_only)>;
  /// Called once per keyframe, when it is first found outside the active window after a job's
  /// window BA (mapping thread; the caller's in deterministic mode).
  using KeyframeFinalHook = std::function<void(Keyframe& keyframe)>;

  /// `stats` and `timings` are the System's: this side writes the place counters of `stats`.
  WindowMapper(const PinholeCamera& camera, const SystemOptions& options, KeyframeHandoff& handoff, SystemStats& stats,
               StageTimings& timings);

  /// The mapping work for a new keyframe; publishes the new tracking reference in the hand-off.
  void mapKeyframe(KeyframeJob job);

  /// The first two keyframes of a segment (mapper idle): `first` and `second` (their poses and
  /// lights as given) with the first one's candidates traced into the second at the
  /// initialiser's depth range, then a window BA. nullopt (and the map as before) when fewer
  /// than 100 points got a depth.
  std::optional<std::pair<Keyframe*, Keyframe*>> initialMap(KeyframeJob first, KeyframeJob second, const InitResult& init);
  /// The final RMS residual (grey levels) of the latest window BA (mapper idle, or the mapping
  /// thread); 0 before the first. After initialMap: how well the first map explains its images.
  double lastBundleAdjustmentRms() const { return last_ba_rms_; }
  /// A tracker against `ref` (mapper idle, or the mapping thread): the window's and ref's
  /// covisible keyframes' points projected into it (`covisible_of_ref`: those keyframes when
  /// already known, else computed).
  /// `pyramid`: the reference image's pyramid when ref's own is released (dormant); it must
  /// outlive the tracker.
  std::unique_ptr<Tracker> makeTracker(Keyframe& ref, const std::vector<Keyframe*>* covisible_of_ref = nullptr,
                                       const ImagePyramid* pyramid = nullptr);
  /// Fixes every keyframe of the map (mapper idle): the segment's tracking was lost.
  void fixAllKeyframes();

  /// The camera as the map uses it: the given one with the focal lengths the BA has estimated
  /// (ba.focal_prior > 0; else the given one). Mapping-side state.
  PinholeCamera camera() const;
  void setVocabulary(const Vocabulary* vocabulary) { vocabulary_ = vocabulary; }
  const KeyframeDatabase& database() const { return database_; }
  /// The local map of a keyframe for its corners' depths (mapping/corner_depths.h): itself, the
  /// keyframes of its segment at most 3 ids away, and the active window when it is of its
  /// segment. Mapper idle (or the mapping thread).
  std::vector<const Keyframe*> localMapOf(const Keyframe& kf) const;
  /// The active window's keyframe ids (oldest first) and the covisible ones of the newest keyframe
  /// (DSM's LMCW, as last computed). Mapper idle.
  std::vector<int> windowIds() const;
  const std::vector<int>& covisibleIds() const { return covisible_ids_; }
  /// Mapper idle only (a map being loaded).
  KeyframeDatabase& database() { return database_; }
  /// A map loaded from a file (mapper idle, before the first frame): its keyframes, ids 0 to
  /// n - 1, are in the map already. They count as retired (the final hook never sees them) and as
  /// consistent for the reuse gate; with `frozen` (--localise-only) their points are constants:
  /// a window BA takes them as targets only, as the anchors. The focal lengths are the map's from
  /// then on (no self-calibration: the loaded points are consistent with them).
  void adoptLoadedMap(int n, bool frozen);
  void setBundleAdjustmentHook(BundleAdjustmentHook hook) { ba_hook_ = std::move(hook); }
  void setKeyframeFinalHook(KeyframeFinalHook hook) { final_hook_ = std::move(hook); }
  /// With loop closing on: the covisible part of the window takes only keyframes at most
  /// `recent` keyframes older than the newest, or ones a loop correction has made consistent
  /// with the current map (id <= the horizon set by reusableUpTo). A drifted map is not reused
  /// before a loop has corrected it. recent = -1: no gate (DSM's reuse of the whole map).
  void setReuseGate(int recent) { reuse_recent_ = recent; }
  /// After a loop correction (mapper idle): keyframes up to this id may be reused.
  void reusableUpTo(int id) { reuse_horizon_ = std::max(reuse_horizon_, id); }

 private:
  Keyframe& createKeyframe(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure,
                           const SE3& T_world_cam, const AffineLight& light);
  void selectCandidates(Keyframe& kf, const cv::Mat& image);
  /// Traces the window's candidates into `target` and activates those that converged and have
  /// been found in at least `min_traces` keyframes.
  void traceAndActivate(Keyframe& target, int min_traces);
  /// Share of `k`'s points (every `stride`-th) that project into the newest keyframe's image
  /// (camera-from-world `T_new_world`) at least `border` pixels inside; nullopt without points.
  std::optional<double> visibleShare(const Keyframe& k, const SE3& T_new_world, size_t stride, double border) const;
  void optimiseWindow();
  /// The active window (oldest first): the keyframes whose poses the BA optimises.
  std::vector<Keyframe*> window();
  /// Drops keyframes from a full window after `newest` joined it (DSO's spatial rule).
  void updateWindow(const Keyframe& newest);
  /// Older keyframes of the current segment (outside the temporal window) that see the most of
  /// `newest`'s view: DSM's covisible part of the Local Map Covisibility Window.
  std::vector<Keyframe*> covisible(const Keyframe& newest, const std::vector<Keyframe*>& temporal);
  void addToPlaceDatabase(Keyframe& kf, const std::vector<Keyframe*>& window_and_covisible);

  // Set at construction, read-only after.
  const PinholeCamera cam_;  ///< the given calibration
  const SystemOptions options_;
  const int cell_size_;  ///< the point selection's grid cell (px)
  KeyframeHandoff& handoff_;
  Map& map_;  ///< the hand-off's
  SystemStats& stats_;
  StageTimings& timings_;
  const Vocabulary* vocabulary_ = nullptr;  ///< set before the first frame
  BundleAdjustmentHook ba_hook_;            ///< set before the first frame
  KeyframeFinalHook final_hook_;            ///< set before the first frame

  // Mapping-side state: written by the mapping thread (by the caller's only while the mapper is
  // idle); read by the caller after System::finish().
  double focal_log_scale_ = 0;  ///< focal self-calibration: camera() = cam_ scaled by exp(this)
  /// Segment of the keyframe being mapped (from its job; the tracking side owns the counter).
  int segment_ = 0;
  double last_ba_rms_ = 0;  ///< final RMS of the latest window BA
  std::vector<Keyframe*> window_;  ///< active window of the current segment, by id
  int reuse_recent_ = -1, reuse_horizon_ = -1;  ///< see setReuseGate
  std::vector<int> covisible_ids_;  ///< covisible keyframes of the newest keyframe (mapKeyframe)
  int frozen_below_ = 0;  ///< keyframes with smaller ids are targets only (adoptLoadedMap)
  bool focal_held_ = false;  ///< a loaded map's camera: no focal self-calibration (adoptLoadedMap)
  std::vector<bool> left_window_;  ///< by keyframe id: found outside the window (final hook called)
  KeyframeDatabase database_;
};

}  // namespace dsmloop
