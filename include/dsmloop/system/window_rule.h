#pragma once
// Which keyframe leaves a full active window: DSO's distance rule on the camera centres.
#include <cstddef>
#include <vector>

#include "dsmloop/geometry/so3.h"

namespace dsmloop {

/// Index into `centres` (the window's keyframes other than the newest) of the keyframe that
/// leaves: the smallest -sqrt(|c_i - newest|) * sum_{j != i} 1 / |c_i - c_j|, i.e. one close to
/// the others and far from the newest. The window stays spread out in space: an old keyframe
/// far from the rest is kept, one of two close ones goes. `centres` must not be empty.
size_t keyframeToDrop(const std::vector<Vec3>& centres, const Vec3& newest);

}  // namespace dsmloop
