#pragma once
// The constant-velocity motion model over gaps between tracked frames: frames dropped upstream
// (--realtime), or missed while tracking was lost, stretch the last motion in proportion.
#include "dsmloop/geometry/se3.h"

namespace dsmloop {

/// The motion over `frames` frames, given `last_motion` measured over `last_frames` frames
/// (both >= 1; otherwise `last_motion` as it is): exp((frames / last_frames) * log(last_motion)).
/// Motions are T_cur_prev in any common frame convention (left-multiplied onto the last pose).
inline SE3 motionOver(const SE3& last_motion, double last_frames, double frames) {
  if (!(last_frames >= 1) || !(frames >= 0) || frames == last_frames) return last_motion;
  return SE3::exp((frames / last_frames) * last_motion.log());
}

}  // namespace dsmloop
