#pragma once
// What a window BA changes (poses, light, fixed flags, the points with their depths and outlier
// flags), saved and restored, for the benches that solve one window's problem several ways from
// the same state.
#include <vector>

#include "dsmloop/mapping/map.h"

namespace dsmloop::bench {

struct WindowState {
  std::vector<SE3> T;
  std::vector<AffineLight> light;
  std::vector<bool> fixed;
  std::vector<std::vector<MapPoint>> points;
};

inline WindowState save(const std::vector<Keyframe*>& w) {
  WindowState s;
  for (const Keyframe* k : w) {
    s.T.push_back(k->T_world_cam);
    s.light.push_back(k->light);
    s.fixed.push_back(k->fixed);
    s.points.push_back(k->points);
  }
  return s;
}

inline void restore(const std::vector<Keyframe*>& w, const WindowState& s) {
  for (size_t i = 0; i < w.size(); ++i) {
    w[i]->T_world_cam = s.T[i];
    w[i]->light = s.light[i];
    w[i]->fixed = s.fixed[i];
    w[i]->points = s.points[i];
  }
}

}  // namespace dsmloop::bench
