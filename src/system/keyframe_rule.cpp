#include "dsmloop/system/keyframe_rule.h"

#include <algorithm>
#include <cmath>

namespace dsmloop {

KeyframeDecision decideKeyframe(const TrackResult& fit, const KeyframeOptions& o, double image_wh, double first_rmse,
                                double dt_s) {
  KeyframeDecision d;
  d.score = o.flow_t_weight * fit.flow_t / image_wh + o.flow_rt_weight * fit.flow_rt / image_wh + o.affine_weight * std::abs(fit.a);
  // Points that left the view are not the reference's fault: the share is of those still in it.
  const bool poorly_explained = fit.visible_ratio > 0 && fit.inlier_ratio < o.min_visible_inliers * fit.visible_ratio;
  d.wanted = d.score > 1.0 || fit.rmse > o.rmse_growth * std::max(first_rmse, o.rmse_floor) || poorly_explained ||
             dt_s > o.max_interval_s;
  d.urgent = d.wanted && (d.score >= o.urgent_score || fit.inlier_ratio < o.urgent_inlier_ratio || poorly_explained);
  return d;
}

}  // namespace dsmloop
