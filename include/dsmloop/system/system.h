#pragma once
// System: the whole odometry/mapping pipeline behind one entry point. Frames go in in play
// order; poses, keyframes and map points come out. Tracking runs on every frame; a keyframe
// triggers candidate depth search, point activation and windowed photometric bundle adjustment.
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/frontend/epipolar.h"
#include "dsmloop/frontend/initializer.h"
#include "dsmloop/frontend/point_selector.h"
#include "dsmloop/frontend/tracker.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/mapping/photometric_ba.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/keyframe_rule.h"
#include "dsmloop/util/timer.h"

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
  int dormant_after = 5;            ///< release a keyframe's pyramid after this many keyframes outside every BA (0: never)
  bool mapping_thread = true;       ///< map in a second thread (false: deterministic, in the caller's thread)
  bool corners = true;              ///< FAST corners in the point selection
  CornerOptions corner;             ///< (corner.cell_px is set to the selection grid)
  std::string vocabulary;           ///< BoW vocabulary file; "" = the shipped default, "none" = no place recognition
  PlaceQueryOptions place;          ///< keyframe database queries
  int seed = 42;

  template <class V>
  void visit(V& v) {
    v("tracker", tracker); v("selector", selector); v("ba", ba); v("init", init); v("keyframe", keyframe); v("epipolar", epipolar);
    v("window_size", window_size); v("window_min_visible", window_min_visible); v("fixed_keyframes", fixed_keyframes); v("covisible_keyframes", covisible_keyframes);
    v("covisible_min_ratio", covisible_min_ratio); v("anchor_keyframes", anchor_keyframes); v("active_points", active_points);
    v("activate_max_rel_interval", activate_max_rel_interval); v("activate_min_traces", activate_min_traces); v("backfill_frames", backfill_frames); v("relocalise_frames", relocalise_frames); v("tracker_max_rmse_growth", tracker_max_rmse_growth); v("tracker_min_explained", tracker_min_explained); v("dormant_after", dormant_after); v("mapping_thread", mapping_thread); v("corners", corners); v("corner", corner);
    v("vocabulary", vocabulary); v("place", place); v("seed", seed);
  }
  void check() const {
    tracker.check(); selector.check(); corner.check(); place.check(); ba.check(); init.check(); keyframe.check(); epipolar.check();
    requireOption(window_size >= 2 && window_size <= 30, "window_size", "must be in [2, 30]");
    requireOption(fixed_keyframes >= 1 && fixed_keyframes < window_size, "fixed_keyframes", "must be in [1, window_size)");
    requireOption(window_min_visible >= 0 && window_min_visible < 1, "window_min_visible", "must be in [0, 1)");
    requireOption(covisible_keyframes >= 0, "covisible_keyframes", "must be >= 0");
    requireOption(anchor_keyframes >= 0, "anchor_keyframes", "must be >= 0");
    requireOption(covisible_min_ratio > 0 && covisible_min_ratio <= 1, "covisible_min_ratio", "must be in (0, 1]");
    requireOption(dormant_after >= 0, "dormant_after", "must be >= 0");
    requireOption(backfill_frames >= 0, "backfill_frames", "must be >= 0");
    requireOption(relocalise_frames >= 0, "relocalise_frames", "must be >= 0");
    requireOption(tracker_max_rmse_growth == 0 || tracker_max_rmse_growth >= 1, "tracker_max_rmse_growth", "must be 0 (off) or >= 1");
    requireOption(tracker_min_explained >= 0 && tracker_min_explained <= 1, "tracker_min_explained", "must be in [0, 1]");
    requireOption(active_points >= 100, "active_points", "must be >= 100");
    requireOption(activate_max_rel_interval > 0, "activate_max_rel_interval", "must be > 0");
    requireOption(activate_min_traces >= 1, "activate_min_traces", "must be >= 1");
  }
};

/// The motion guess a frame's fit started from (System::trackWithHypotheses).
enum class TrackHypothesis { ConstantVelocity = 0, NoMotion, HalfMotion, DoubleMotion, RotatedGuess, LargerMotion, Relocalised };
const char* toString(TrackHypothesis h);

struct FrameRecord {
  size_t index = 0;
  int64_t t_ns = 0;
  bool tracked = false;
  int ref_kf = -1;      ///< keyframe the pose is relative to
  SE3 T_ref_cam;        ///< pose relative to that keyframe (updated keyframes move the frame)
  double rmse = 0;
  // How the frame was tracked (written to tracking.csv): the fit's inlier and visible shares,
  // optical flow and relative gain against the reference, and which motion hypothesis won
  // (none for frames posed by the initialiser).
  double inlier_ratio = 0, visible_ratio = 0, flow_t = 0, flow_rt = 0, a = 0;
  double explained = 0;  ///< inliers / reference points still in view (explainedShare)
  std::optional<TrackHypothesis> hypothesis;
  bool keyframe = false;  ///< the frame became a keyframe

  /// Marks the frame tracked by `fit` against keyframe `ref`, found from guess `how`.
  void setFit(int ref, const TrackResult& fit, TrackHypothesis how) {
    tracked = true;
    ref_kf = ref;
    T_ref_cam = fit.T_cur_ref.inverse();
    rmse = fit.rmse;
    inlier_ratio = fit.inlier_ratio;
    visible_ratio = fit.visible_ratio;
    flow_t = fit.flow_t;
    flow_rt = fit.flow_rt;
    a = fit.a;
    explained = explainedShare(fit);
    hypothesis = how;
  }
};

struct SystemStats {
  int frames = 0, frames_tracked = 0, lost = 0, initialisations = 0, skipped = 0;
  int relocalisations = 0;  ///< losses ended by resuming the old map (no new segment)
  int place_queries = 0, place_candidates = 0;
  int init_attempts = 0;         ///< initialisation attempts started (restarts included)
  InitFailure init_failure = InitFailure::None;  ///< while there is no map: why not (the initialiser's last reason)
};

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
  void setVocabulary(const Vocabulary* vocabulary) { vocabulary_ = vocabulary; }
  const KeyframeDatabase& database() const { return database_; }
  /// Waits for the mapping thread to finish its work; call before reading the results.
  void finish();
  /// For benchmarks: called (in the mapping thread) just before each window BA with its
  /// keyframes (window, covisible, anchors) and how many of the last ones host no points in it.
  /// The hook may change the keyframes only if it restores them.
  using BundleAdjustmentHook = std::function<void(const std::vector<Keyframe*>& keyframes, size_t targets_only)>;
  void setBundleAdjustmentHook(BundleAdjustmentHook hook) { ba_hook_ = std::move(hook); }

  const Map& map() const { return map_; }
  const std::vector<FrameRecord>& frames() const { return frames_; }
  /// World pose of a frame record (through its keyframe's current pose).
  std::optional<SE3> framePose(const FrameRecord& f) const;
  const SystemStats& stats() const { return stats_; }
  const StageTimings& timings() const { return timings_; }
  bool initialised() const { return state_ == State::Tracking; }
  /// The camera as the map uses it: the given one with the focal lengths the BA has estimated
  /// (ba.focal_prior > 0; else the given one). Mapping-side state: read it after finish(). (A
  /// segment started after a tracking loss is initialised with the given camera, then refined.)
  PinholeCamera camera() const;

 private:
  enum class State { Initialising, Tracking };
  struct Pending {
    size_t index;
    int64_t t_ns;
    cv::Mat image;
    double exposure;
  };
  struct KeyframeJob {
    ImagePyramid pyr;
    cv::Mat image;
    size_t index = 0;
    int64_t t_ns = 0;
    double exposure = 1.0;
    SE3 T_world_cam;
    AffineLight light;
    size_t frame_record = 0;  ///< index into frames_ of the keyframe's own frame
  };
  struct ReferenceUpdate {
    std::unique_ptr<Tracker> tracker;
    Keyframe* kf = nullptr;
    size_t frame_record = 0;
    /// The window's poses when it was published: the tracking thread may adopt it while the
    /// mapper is already optimising the next keyframe's window (and writing those poses).
    std::vector<std::pair<const Keyframe*, SE3>> poses;
  };
  void initialise(const cv::Mat& image, size_t index, int64_t t_ns, double exposure);
  /// The mapping work for a new keyframe (mapping thread, or the caller's in deterministic mode).
  void mapKeyframe(KeyframeJob job);
  void mappingLoop();
  void waitMappingIdle();
  /// Switches tracking to the newest published reference keyframe, if there is one.
  void adoptReference();
  /// A tracker against `ref`: the window's and ref's covisible keyframes' points projected into it
  /// (`covisible_of_ref`: those keyframes when already known, else computed).
  std::unique_ptr<Tracker> makeTracker(Keyframe& ref, const std::vector<Keyframe*>* covisible_of_ref = nullptr);
  TrackResult trackWithHypotheses(const ImagePyramid& pyr, size_t index, TrackHypothesis* winner = nullptr);
  /// The last frame-to-frame motion of the tracking (T_last_ref_ after T_prev_ref_), continued
  /// at constant velocity over `frames` frames.
  SE3 lastMotionOver(double frames) const;
  bool bootstrap(const InitResult& init);
  void track(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure);
  Keyframe& createKeyframe(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure,
                           const SE3& T_world_cam, const AffineLight& light);
  void selectCandidates(Keyframe& kf, const cv::Mat& image);
  /// Traces the window's candidates into `target` and activates those that converged and have
  /// been found in at least `min_traces` keyframes.
  void traceAndActivate(Keyframe& target, int min_traces);
  /// Share of `k`'s points (every `stride`-th) that project into the newest keyframe's image
  /// (camera-from-world `T_new_world`) at least `border` pixels inside; nullopt without points.
  std::optional<double> visibleShare(const Keyframe& k, const SE3& T_new_world, size_t stride, double border) const;
  /// The record of the frame with this play index (searched from the newest).
  FrameRecord* recordOf(size_t index);
  void optimiseWindow();
  /// The active window (oldest first): the keyframes whose poses the BA optimises.
  std::vector<Keyframe*> window();
  /// Drops keyframes from a full window after `newest` joined it (DSO's spatial rule).
  void updateWindow(const Keyframe& newest);
  /// Older keyframes of the current segment (outside the temporal window) that see the most of
  /// `newest`'s view: DSM's covisible part of the Local Map Covisibility Window.
  std::vector<Keyframe*> covisible(const Keyframe& newest, const std::vector<Keyframe*>& temporal);

  PinholeCamera cam_;  ///< the given calibration
  double focal_log_scale_ = 0;  ///< focal self-calibration (mapping thread): camera() = cam_ scaled by exp(this)
  SystemOptions options_;
  Map map_;
  std::unique_ptr<Tracker> tracker_;
  std::unique_ptr<Initializer> initializer_;
  State state_ = State::Initialising;
  std::vector<Pending> pending_;
  std::deque<Pending> before_init_;  ///< frames of failed initialisation attempts (bounded)
  std::vector<FrameRecord> frames_;
  SystemStats stats_;
  StageTimings timings_;
  int segment_ = 0;
  Keyframe* ref_ptr_ = nullptr;
  // Mapping thread: one job at a time; the tracker only submits when it is idle.
  std::thread mapper_;
  std::mutex job_mutex_;
  std::condition_variable job_cv_;
  std::optional<KeyframeJob> job_;
  bool mapper_busy_ = false;
  bool stop_mapper_ = false;
  std::optional<ReferenceUpdate> published_;
  double first_rmse_ = 0;
  int deferred_ = 0;  ///< frames a wanted keyframe has been put off (mapper busy)
  SE3 T_last_ref_, T_prev_ref_;  ///< last two frames relative to the reference keyframe
  size_t last_index_ = 0, prev_index_ = 0;  ///< their frame indices (dropped frames leave gaps)
  double recent_rmse_ = 0;  ///< running mean of the tracked frames' RMSE (0: none yet in this segment)
  double last_a_ = 0, last_b_ = 0;
  std::optional<SE3> anchor_T_world_cam_;  ///< where a new segment starts (last good pose)
  int lost_segment_ = -1;      ///< segment whose tracking was lost and may be resumed (-1: none)
  int frames_since_loss_ = 0;
  struct RelocCandidate {
    size_t index;     ///< the frame that fitted
    TrackResult fit;  ///< its fit against the lost reference
  };
  std::optional<RelocCandidate> reloc_candidate_;  ///< a fit awaiting the next frame's confirmation
  std::optional<TrackResult> resume_result_;       ///< the confirming frame's fit, for track()
  /// Tries the frame against the lost segment's reference; resumes it when the previous frame's
  /// fit is confirmed by this one (true: the frame is to be tracked as usual).
  bool relocalise(const ImagePyramid& pyr, size_t index);
  int cell_size_ = 0;
  std::vector<Keyframe*> window_;  ///< active window of the current segment, by id
  const Vocabulary* vocabulary_ = nullptr;
  BundleAdjustmentHook ba_hook_;
  KeyframeDatabase database_;
  void addToPlaceDatabase(Keyframe& kf, const std::vector<Keyframe*>& window_and_covisible);
};

}  // namespace dsmloop
