#pragma once
// When a tracked frame becomes a keyframe: DSO's optical-flow score, residual growth, the time
// since the reference, and how much of the view the reference still explains.
#include "dsmloop/frontend/tracker.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct KeyframeOptions {
  double flow_t_weight = 0.04 * 1120;   ///< weight of translational flow / (w + h)
  double flow_rt_weight = 0.02 * 1120;  ///< weight of rotational+translational flow / (w + h)
  double affine_weight = 2.0;           ///< weight of |relative a|
  double rmse_growth = 2.0;             ///< new keyframe when the RMSE exceeds this x the first one
  /// The first RMSE (against a new reference) is taken as at least this (grey levels) in the
  /// RMSE-growth test: right after a keyframe of an almost still camera it can be a fraction of
  /// the interpolation noise (0.8-1.5 against 3-5 on noise-free renders while the drone hovers),
  /// which sub-pixel motion alone then doubles; a frame fitted to under 2 x 3 grey levels is
  /// explained by its reference. 0: off (DSO's rule).
  double rmse_floor = 3.0;
  /// New keyframe, made at once (tracking waits for a busy mapper), when fewer of the reference
  /// points still in view fit than this share (inliers / visible points): the reference no
  /// longer explains the frame (part of the scene moving, as the hand-moved board of the desk
  /// sequence). 0: off.
  double min_visible_inliers = 0.9;
  double max_interval_s = 2.0;          ///< new keyframe at least this often
  double urgent_score = 2.0;            ///< with a busy mapper, tracking waits for it above this score
  double urgent_inlier_ratio = 0.7;     ///< ... or when the tracking inlier share falls below this
  int max_deferred_frames = 1;          ///< ... or when the keyframe was put off this many frames already
  /// Threaded mode: a keyframe wanted while the previous keyframe is still being mapped is
  /// decided against that newest keyframe, not against the older reference the frame was tracked
  /// on (which makes near copies of the newest keyframe: 35-50 % more keyframes than the
  /// deterministic mode on the rendered EuRoC-trajectory rooms). Not urgent: asked again once the
  /// newest keyframe is the reference; urgent: tracking waits for it, tracks the frame again
  /// against it and decides again. false: the older rule (max_deferred_frames only).
  bool decide_on_newest = true;

  template <class V>
  void visit(V& v) {
    v("flow_t_weight", flow_t_weight); v("flow_rt_weight", flow_rt_weight); v("affine_weight", affine_weight);
    v("rmse_growth", rmse_growth); v("rmse_floor", rmse_floor); v("min_visible_inliers", min_visible_inliers); v("max_interval_s", max_interval_s);
    v("urgent_score", urgent_score);
    v("urgent_inlier_ratio", urgent_inlier_ratio); v("max_deferred_frames", max_deferred_frames);
    v("decide_on_newest", decide_on_newest);
  }
  void check() const {
    requireOption(flow_t_weight >= 0 && flow_rt_weight >= 0 && affine_weight >= 0, "keyframe weights", "must be >= 0");
    requireOption(rmse_growth > 1, "keyframe.rmse_growth", "must be > 1");
    requireOption(rmse_floor >= 0, "keyframe.rmse_floor", "must be >= 0");
    requireOption(min_visible_inliers >= 0 && min_visible_inliers < 1, "keyframe.min_visible_inliers", "must be in [0, 1)");
    requireOption(max_interval_s > 0, "keyframe.max_interval_s", "must be > 0");
    requireOption(urgent_score > 0, "keyframe.urgent_score", "must be > 0");
    requireOption(urgent_inlier_ratio >= 0 && urgent_inlier_ratio <= 1, "keyframe.urgent_inlier_ratio", "must be in [0, 1]");
    requireOption(max_deferred_frames >= 0, "keyframe.max_deferred_frames", "must be >= 0");
  }
};

struct KeyframeDecision {
  bool wanted = false;  ///< the frame should become a keyframe
  bool urgent = false;  ///< ... and tracking should wait for a busy mapper rather than put it off
  double score = 0;     ///< the flow score (> 1 wants a keyframe)
};

/// The decision for a frame tracked as `fit` against its reference. `image_wh` is the image's
/// width + height (the flow weights are per w + h), `first_rmse` the RMSE of the first frame
/// tracked against this reference, `dt_s` the time since the reference. A keyframe is wanted
/// when the flow score exceeds 1, the RMSE grew past rmse_growth x max(first_rmse, rmse_floor), fewer than
/// min_visible_inliers of the reference points still in view fit, or max_interval_s passed.
/// It is urgent when the score exceeds urgent_score, the inlier share (of all reference points)
/// falls below urgent_inlier_ratio, or the visible points are poorly explained.
KeyframeDecision decideKeyframe(const TrackResult& fit, const KeyframeOptions& options, double image_wh, double first_rmse,
                                double dt_s);

}  // namespace dsmloop
