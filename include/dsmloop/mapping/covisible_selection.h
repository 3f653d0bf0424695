#pragma once
// DSM's choice of the covisible part of the Local Map Covisibility Window: old keyframes that fill
// the regions of the newest keyframe's image which the temporal window leaves empty.
//
// The points of the temporal window, projected into the newest keyframe, mark cells of a coarse
// grid over its image; a distance map gives each cell its distance (in cells) to the nearest
// marked one. A candidate keyframe's score is the sum of that distance over the distinct cells
// its own projected points fall in: large where it sees much of what the window does not see,
// zero where it only repeats the window. The best candidate is taken, its cells are marked, the
// distance map is computed again, and so on up to the budget (a candidate that adds nothing is
// never taken).
#include <vector>

#include "dsmloop/io/camera.h"

namespace dsmloop {

struct CovisibleCandidate {
  std::vector<Vec2> pixels;  ///< its points projected into the newest keyframe (inside the image)
};

/// Indices into `candidates` in the order taken (at most `budget`). `window_pixels`: the temporal
/// window's points projected into the newest keyframe; `cell_px`: the grid's cell size.
std::vector<int> selectByDistanceMap(int width, int height, const std::vector<Vec2>& window_pixels,
                                     const std::vector<CovisibleCandidate>& candidates, int budget, int cell_px = 16);

/// The distance map (in cells, city-block) of a grid with `marked` cells (row-major, w x h); the
/// distance is w + h where nothing is marked (exposed for tests).
std::vector<int> cellDistanceMap(const std::vector<char>& marked, int w, int h);

}  // namespace dsmloop
