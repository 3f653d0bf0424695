#pragma once
// FrameTracker: the per-frame tracking side of the System (caller's thread). It initialises a
// segment (the initialiser, then the first two keyframes through the mapper, then the frames in
// between and before tracked against them), tracks every frame against the current reference
// keyframe from several motion hypotheses, relocalises against the lost reference after a
// loss (else starts a new segment), keeps the frame records and the motion state, and decides
// when a frame becomes a keyframe: then it returns a KeyframeJob for the mapper. It adopts the
// references the mapper publishes in the hand-off.
#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/frontend/initializer.h"
#include "dsmloop/frontend/tracker.h"
#include "dsmloop/image/pyramid.h"
#include "dsmloop/system/keyframe_handoff.h"
#include "dsmloop/system/system_options.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

class WindowMapper;

/// The motion guess a frame's fit started from (FrameTracker::trackWithHypotheses).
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

class FrameTracker {
 public:
  /// `mapper`: used directly only while it is idle (initialisation, a tracking loss);
  /// `stats` and `timings` are the System's (this side writes all counters but the place ones).
  FrameTracker(const PinholeCamera& camera, const SystemOptions& options, KeyframeHandoff& handoff, WindowMapper& mapper,
               SystemStats& stats, StageTimings& timings);

  /// Processes one frame (see System::addFrame); returns the keyframe job when the frame is to
  /// become a keyframe. The caller hands it to the mapper (inline in deterministic mode, then
  /// calls adoptReference()).
  std::optional<KeyframeJob> addFrame(size_t index, int64_t t_ns, const cv::Mat& image, double exposure_ms);
  /// A frame that could not be read (counted, not tracked).
  void skipFrame(size_t index, int64_t t_ns);
  /// Switches tracking to the newest published reference keyframe, if there is one; returns
  /// T_old_new (the new reference in the old one's frame) when it did.
  std::optional<SE3> adoptReference();
  /// At the end of the run (mapper idle): the young frames not yet tracked again (a threaded
  /// mapper never idle when it was due) are tracked again now.
  void finish();

  bool initialised() const { return state_ == State::Tracking; }
  /// The reference points the latest frame was tracked against that are in its view, in its
  /// camera frame; empty when it was not tracked (or its reference has gone since).
  std::vector<Eigen::Vector3f> latestTrackedPoints() const;
  /// The map segment the frames go into now.
  int segment() const { return segment_; }
  /// Before the first frame: the first segment this tracker starts (a loaded map holds the
  /// lower ones).
  void startSegmentsAt(int segment) { segment_ = segment; }
  const std::vector<FrameRecord>& frames() const { return frames_; }
  /// After a loop correction was applied to the map's keyframes (mapper idle): the frames follow
  /// their reference keyframes (relative translations times the keyframe's scale factor, by
  /// keyframe id), the motion model and a pending relocalisation too, the tracker is rebuilt on
  /// the corrected map, the segment ids follow the merges.
  void applyCorrection(const MapCorrection& correction, const std::vector<double>& scale_by_keyframe);

 private:
  enum class State { Initialising, Tracking };
  struct Pending {
    size_t index;
    int64_t t_ns;
    cv::Mat image;
    double exposure;
  };
  struct RelocCandidate {
    size_t index;     ///< the frame that fitted
    TrackResult fit;  ///< its fit against the lost reference
  };

  void initialise(const cv::Mat& image, size_t index, int64_t t_ns, double exposure);
  bool bootstrap(const InitResult& init);
  std::optional<KeyframeJob> track(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure);
  TrackResult trackWithHypotheses(const ImagePyramid& pyr, size_t index, TrackHypothesis* winner = nullptr);
  /// The last frame-to-frame motion of the tracking (T_last_ref_ after T_prev_ref_), continued
  /// at constant velocity over `frames` frames.
  SE3 lastMotionOver(double frames) const;
  /// Tries the frame against the lost segment's reference; resumes it when the previous frame's
  /// fit is confirmed by this one (true: the frame is to be tracked as usual).
  bool relocalise(const ImagePyramid& pyr, size_t index);
  /// The record of the frame with this play index (searched from the newest).
  FrameRecord* recordOf(size_t index);
  /// Tracks the young frames again (mapper idle), each from its pose against its reference
  /// keyframe as the map is now; a fit that explains the view and stays near the old pose
  /// replaces it. Then the segment is no longer young.
  void retrackYoungFrames();

  // Set at construction.
  const PinholeCamera cam_;  ///< the given calibration
  const SystemOptions options_;
  KeyframeHandoff& handoff_;
  WindowMapper& mapper_;
  SystemStats& stats_;
  StageTimings& timings_;

  // All below: caller's thread only.
  State state_ = State::Initialising;
  std::unique_ptr<Tracker> tracker_;  ///< against ref_ptr_ (a keyframe of the hand-off's map)
  Keyframe* ref_ptr_ = nullptr;
  std::unique_ptr<Initializer> initializer_;
  std::vector<Pending> pending_;     ///< frames of the current initialisation attempt
  std::deque<Pending> before_init_;  ///< frames of failed initialisation attempts (bounded)
  std::vector<FrameRecord> frames_;
  /// The current map segment (a new one after each loss; handed to the mapper in each job).
  int segment_ = 0;
  double first_rmse_ = 0;
  int deferred_ = 0;  ///< frames a wanted keyframe has been put off (mapper busy)
  SE3 T_last_ref_, T_prev_ref_;  ///< last two frames relative to the reference keyframe
  size_t last_index_ = 0, prev_index_ = 0;  ///< their frame indices (dropped frames leave gaps)
  double recent_rmse_ = 0;  ///< running mean of the tracked frames' RMSE (0: none yet in this segment)
  double last_a_ = 0, last_b_ = 0;
  std::optional<SE3> anchor_T_world_cam_;  ///< where a new segment starts (last good pose)
  int lost_segment_ = -1;      ///< segment whose tracking was lost and may be resumed (-1: none)
  int frames_since_loss_ = 0;
  std::optional<RelocCandidate> reloc_candidate_;  ///< a fit awaiting the next frame's confirmation
  std::optional<TrackResult> resume_result_;       ///< the confirming frame's fit, for track()
  /// Frames posed while the segment is young (before it has retrack_young_keyframes keyframes),
  /// kept to be tracked again (retrackYoungFrames) with a copy of the image.
  struct YoungFrame {
    size_t index;
    cv::Mat image;
  };
  std::vector<YoungFrame> young_frames_;
  bool young_ = false;          ///< the segment's young frames are still to be tracked again
  int segment_keyframes_ = 0;   ///< keyframes made in the current segment (the initial two included)
};

}  // namespace dsmloop
