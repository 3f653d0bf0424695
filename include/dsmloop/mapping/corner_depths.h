#pragma once
// Depths for a keyframe's corners (the loop closure's PnP and Sim(3) need them): most corners
// host no map point of their own (the activation budget is spread over the window, and a corner
// is only one candidate among many), but the local map has points all around them.
#include <vector>

#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"

namespace dsmloop {

/// Inverse depths (in `kf`'s frame, map units) of `kf`'s corners, by corner index: the corner's
/// own map point when it has one (not an outlier), else the nearest point of `hosts` projected
/// into `kf` within `radius_px` (the nearest surface when several points share a pixel), else 0.
/// `hosts` are keyframes of the same map (kf itself may be among them); radius_px <= 0: own
/// points only.
std::vector<double> cornerDepths(const Keyframe& kf, const std::vector<const Keyframe*>& hosts, const PinholeCamera& camera,
                                 double radius_px);

}  // namespace dsmloop
