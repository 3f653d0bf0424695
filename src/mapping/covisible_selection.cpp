#include "dsmloop/mapping/covisible_selection.h"

#include <algorithm>

namespace dsmloop {

std::vector<int> cellDistanceMap(const std::vector<char>& marked, int w, int h) {
  const int far = w + h;
  std::vector<int> d(static_cast<size_t>(w) * h, far);
  auto at = [&](int x, int y) -> int& { return d[static_cast<size_t>(y) * w + x]; };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (marked[static_cast<size_t>(y) * w + x]) at(x, y) = 0;
  // Two passes (forward and backward) give the exact city-block distance.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      int& v = at(x, y);
      if (x > 0) v = std::min(v, at(x - 1, y) + 1);
      if (y > 0) v = std::min(v, at(x, y - 1) + 1);
    }
  for (int y = h - 1; y >= 0; --y)
    for (int x = w - 1; x >= 0; --x) {
      int& v = at(x, y);
      if (x + 1 < w) v = std::min(v, at(x + 1, y) + 1);
      if (y + 1 < h) v = std::min(v, at(x, y + 1) + 1);
    }
  return d;
}

std::vector<int> selectByDistanceMap(int width, int height, const std::vector<Vec2>& window_pixels,
                                     const std::vector<CovisibleCandidate>& candidates, int budget, int cell_px) {
  const int w = std::max(1, (width + cell_px - 1) / cell_px), h = std::max(1, (height + cell_px - 1) / cell_px);
  auto cellOf = [&](const Vec2& p) -> int {
    const int x = std::clamp(static_cast<int>(p.x() / cell_px), 0, w - 1);
    const int y = std::clamp(static_cast<int>(p.y() / cell_px), 0, h - 1);
    return y * w + x;
  };
  std::vector<char> marked(static_cast<size_t>(w) * h, 0);
  for (const Vec2& p : window_pixels) marked[static_cast<size_t>(cellOf(p))] = 1;
  // Each candidate's distinct cells.
  std::vector<std::vector<int>> cells(candidates.size());
  for (size_t c = 0; c < candidates.size(); ++c) {
    for (const Vec2& p : candidates[c].pixels) cells[c].push_back(cellOf(p));
    std::sort(cells[c].begin(), cells[c].end());
    cells[c].erase(std::unique(cells[c].begin(), cells[c].end()), cells[c].end());
  }
  std::vector<int> taken;
  std::vector<char> used(candidates.size(), 0);
  while (static_cast<int>(taken.size()) < budget) {
    const std::vector<int> dist = cellDistanceMap(marked, w, h);
    long best_score = 0;
    int best = -1;
    for (size_t c = 0; c < candidates.size(); ++c) {
      if (used[c]) continue;
      long s = 0;
      for (int k : cells[c]) s += dist[static_cast<size_t>(k)];
      if (s > best_score) {  // ties: the earlier candidate
        best_score = s;
        best = static_cast<int>(c);
      }
    }
    if (best < 0) break;
    used[static_cast<size_t>(best)] = 1;
    taken.push_back(best);
    for (int k : cells[static_cast<size_t>(best)]) marked[static_cast<size_t>(k)] = 1;
  }
  return taken;
}

}  // namespace dsmloop
