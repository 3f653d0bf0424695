#pragma once
// System: the whole odometry/mapping pipeline behind one entry point. Frames go in in play
// order; poses, keyframes and map points come out. Tracking runs on every frame; a keyframe
// triggers candidate depth search, point activation and windowed photometric bundle adjustment.
//
// The System is the thin owner of the parts: the FrameTracker (per frame, caller's thread), the
// WindowMapper (per keyframe, mapping thread), the KeyframeHandoff between them (the Map, the
// job inbox, the published reference) and the mapping thread itself.
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/loop/loop_closer.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/frame_tracker.h"
#include "dsmloop/system/keyframe_handoff.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/system/system_options.h"
#include "dsmloop/system/window_mapper.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

class System {
 public:
  System(const PinholeCamera& camera, const SystemOptions& options);
  ~System();

  /// Processes one undistorted grey frame: CV_8U, or CV_32F (photometrically corrected
  /// irradiance on the 0..255 scale; tracking and mapping use it as it is, the corner detector and
  /// the initialiser's KLT an 8-bit copy). exposure_ms <= 0 when unknown.
  void addFrame(size_t index, int64_t t_ns, const cv::Mat& image, double exposure_ms = 0.0);
  /// Call for a frame that could not be read (counted, not tracked).
  void skipFrame(size_t index, int64_t t_ns);
  /// Enables place recognition: every keyframe's corner descriptors become a BoW vector in the
  /// keyframe database, queried before it is added. The vocabulary must outlive the System.
  /// With options.loop.enabled it also starts the loop closer (its own thread; inline in the
  /// deterministic mode).
  void setVocabulary(const Vocabulary* vocabulary);
  const KeyframeDatabase& database() const { return mapper_->database(); }
  /// The vocabulary given to setVocabulary (nullptr: none).
  const Vocabulary* vocabulary() const { return vocabulary_; }
  /// Starts from a saved map (`dsmloop run --load-map`): call once, after setVocabulary, before
  /// the first frame. The map's keyframes join the map as they are (ids 0 to n - 1, retired,
  /// fixed), its BoW vectors the keyframe database, and the loop closer takes them as vertices
  /// held fixed in every pose-graph optimisation: the session starts a map segment of its own and
  /// is placed in the loaded map by a loop to it (place recognition + the loop verification),
  /// after which it tracks against the loaded keyframes (DSM's reuse) and extends the map, in the
  /// loaded map's frame and scale. `localise_only`: the loaded keyframes' points are constants too
  /// (window BAs take them as targets only): the loaded map is not changed. The map's focal
  /// lengths are kept (no self-calibration after a load). Throws InputError
  /// naming `source` when the map cannot be used here: no vocabulary or loop closer, another
  /// vocabulary, no place database, another image size than the camera's.
  void loadMap(MapFile map, bool localise_only, const std::string& source);
  /// With a loaded map: where this session stands in it.
  struct Localisation {
    int map_keyframes = 0;  ///< keyframes loaded (ids 0 to map_keyframes - 1); 0: no map loaded
    bool localise_only = false;
    /// When the tracked segment first joined the loaded map's (a loop to it applied): the frames
    /// given to the system by then, the newest one's index, and the wall time since the first.
    std::optional<size_t> first_frames;
    size_t first_frame_index = 0;
    double first_wall_s = 0;
  };
  const Localisation& localisation() const { return localisation_; }
  /// Whether a keyframe is in the loaded map's frame (its segment is one of the map's); without a
  /// loaded map, true.
  bool inMapFrame(const Keyframe& kf) const;
  /// The reference points the latest frame was tracked against that are in its view, in its
  /// camera frame (the viewer's "tracked points"). Caller's thread, between frames.
  std::vector<Eigen::Vector3f> trackedPoints() const { return tracker_->latestTrackedPoints(); }
  /// The active window's keyframe ids and the newest keyframe's covisible ones (DSM's LMCW).
  /// With the mapper idle (runWhenMapperIdle, or after finish()).
  std::vector<int> windowKeyframes() const { return mapper_->windowIds(); }
  std::vector<int> covisibleKeyframes() const { return mapper_->covisibleIds(); }
  /// The map's accepted loop edges (keyframe ids): a loaded map's, then this session's.
  std::vector<std::pair<int, int>> acceptedLoops() const;
  /// Waits for the mapping thread to finish its work; call before reading the results.
  void finish();
  /// For benchmarks: called (in the mapping thread) just before each window BA with its
  /// keyframes (window, covisible, anchors) and how many of the last ones host no points in it.
  /// The hook may change the keyframes only if it restores them.
  using BundleAdjustmentHook = WindowMapper::BundleAdjustmentHook;
  void setBundleAdjustmentHook(BundleAdjustmentHook hook) { mapper_->setBundleAdjustmentHook(std::move(hook)); }
  /// For the loop closer: called once per keyframe when it leaves the active window for the
  /// first time, after its last window BA (its pose is fixed from then on and its candidates are
  /// gone; as a covisible keyframe its points may still be refined by a later window BA). Runs in
  /// the mapping thread (the caller's in deterministic mode) inside a keyframe job: the hook must
  /// not block on the mapper. Keyframes still in the window at finish() are not reported. Unset
  /// by default; set it before the first frame.
  using KeyframeFinalHook = WindowMapper::KeyframeFinalHook;
  void setKeyframeFinalHook(KeyframeFinalHook hook) { user_final_hook_ = std::move(hook); }
  /// Runs `fn` once with the map quiescent: between two keyframe jobs, in the mapping thread
  /// (queued; the functions queued run in order before the next job, and finish() waits for
  /// them). In deterministic mode: at once in the caller's thread, or, when called during
  /// addFrame (from a hook), right after that frame's mapping work. Any thread in threaded mode;
  /// the caller's only in deterministic mode.
  void runWhenMapperIdle(std::function<void()> fn);

  const Map& map() const { return handoff_.map(); }
  const std::vector<FrameRecord>& frames() const { return tracker_->frames(); }
  /// World pose of a frame record (through its keyframe's current pose).
  std::optional<SE3> framePose(const FrameRecord& f) const;
  const SystemStats& stats() const { return stats_; }
  const StageTimings& timings() const { return timings_; }
  bool initialised() const { return tracker_->initialised(); }
  /// The camera as the map uses it: the given one with the focal lengths the BA has estimated
  /// (ba.focal_prior > 0; else the given one). Mapping-side state: read it after finish(). (A
  /// segment started after a tracking loss is initialised with the given camera, then refined.)
  PinholeCamera camera() const { return mapper_->camera(); }
  /// The loop closer (nullptr when loops are off or there is no vocabulary): records and stats.
  const LoopCloser* loopCloser() const { return loop_.get(); }

 private:
  void mappingLoop();
  /// Deterministic mode: runs the functions queued by runWhenMapperIdle during addFrame.
  void runQueuedInline();
  /// Applies the loop closer's pending correction, if any: waits for the mapper to be idle,
  /// corrects every keyframe (pose, depths), then the tracker's frames and reference.
  void applyLoopCorrection();

  SystemOptions options_;
  // Reports, written by both parts (the tracker all counters but the place ones, the mapper
  // those; StageTimings locks itself).
  SystemStats stats_;
  StageTimings timings_;
  KeyframeHandoff handoff_;
  std::unique_ptr<WindowMapper> mapper_;
  std::unique_ptr<FrameTracker> tracker_;
  std::unique_ptr<LoopCloser> loop_;  ///< after mapper_: destroyed (thread joined) before it
  KeyframeFinalHook user_final_hook_;
  const Vocabulary* vocabulary_ = nullptr;
  Localisation localisation_;
  std::vector<int> map_segments_;                 ///< segments of the loaded keyframes (sorted)
  std::vector<std::pair<int, int>> loaded_loops_;  ///< the loaded map's loop edges
  std::optional<std::chrono::steady_clock::time_point> first_frame_time_;
  bool in_add_frame_ = false;  ///< deterministic mode: inside addFrame (runWhenMapperIdle queues)
  std::thread mapping_thread_;
};

}  // namespace dsmloop
