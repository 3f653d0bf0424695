#include "dsmloop/frontend/point_selector.h"

#include <algorithm>
#include <cmath>

namespace dsmloop {

int selectionCellSize(int width, int height, int target_points) {
  // Not every cell holds a pixel above the threshold: aim at ~1.4 cells per wanted point.
  const double cells = 1.4 * target_points;
  return std::max(3, static_cast<int>(std::lround(std::sqrt(static_cast<double>(width) * height / cells))));
}

namespace {
std::vector<float> blockThresholds(const PyramidLevel& L, int block, double add, double min_grad, int* nbx, int* nby) {
  const int bx = (L.width + block - 1) / block, by = (L.height + block - 1) / block;
  std::vector<float> th(static_cast<size_t>(bx) * by);
  std::vector<int> hist(51);
  for (int j = 0; j < by; ++j)
    for (int i = 0; i < bx; ++i) {
      std::fill(hist.begin(), hist.end(), 0);
      int n = 0;
      for (int y = j * block; y < std::min(L.height, (j + 1) * block); ++y)
        for (int x = i * block; x < std::min(L.width, (i + 1) * block); ++x) {
          const int g = std::min(50, static_cast<int>(std::sqrt(L.grad_sq[static_cast<size_t>(y) * L.width + x])));
          ++hist[static_cast<size_t>(g)];
          ++n;
        }
      int acc = 0, med = 50;
      for (int k = 0; k < 51; ++k) {
        acc += hist[static_cast<size_t>(k)];
        if (acc * 2 >= n) { med = k; break; }
      }
      th[static_cast<size_t>(j) * bx + i] = static_cast<float>(std::max(min_grad, med + add));
    }
  // Smooth over 3x3 blocks so neighbouring blocks do not jump.
  std::vector<float> sm(th.size());
  for (int j = 0; j < by; ++j)
    for (int i = 0; i < bx; ++i) {
      float s = 0;
      int c = 0;
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int ii = i + di, jj = j + dj;
          if (ii < 0 || jj < 0 || ii >= bx || jj >= by) continue;
          s += th[static_cast<size_t>(jj) * bx + ii];
          ++c;
        }
      sm[static_cast<size_t>(j) * bx + i] = s / static_cast<float>(c);
    }
  *nbx = bx;
  *nby = by;
  return sm;
}
}  // namespace

SelectedPoints selectPoints(const ImagePyramid& pyr, const PointSelectorOptions& options,
                            const std::vector<Eigen::Vector2f>& corner_pixels, int cell_size) {
  const PyramidLevel& L = pyr.level(0);
  int nbx = 0, nby = 0;
  const std::vector<float> th = blockThresholds(L, options.threshold_block, options.threshold_add, options.min_gradient, &nbx, &nby);
  SelectedPoints out;
  out.cell_size = cell_size;
  const int d = cell_size;
  const int cx = (L.width + d - 1) / d, cy = (L.height + d - 1) / d;
  std::vector<char> occupied(static_cast<size_t>(cx) * cy, 0);
  for (const auto& c : corner_pixels) {
    const int i = static_cast<int>(c.x()) / d, j = static_cast<int>(c.y()) / d;
    if (i >= 0 && j >= 0 && i < cx && j < cy) occupied[static_cast<size_t>(j) * cx + i] = 1;
  }
  const int b = options.border;
  for (int j = 0; j < cy; ++j)
    for (int i = 0; i < cx; ++i) {
      if (occupied[static_cast<size_t>(j) * cx + i]) continue;
      float best = 0;
      Eigen::Vector2i best_px(-1, -1);
      for (int y = std::max(b, j * d); y < std::min(L.height - b, (j + 1) * d); ++y)
        for (int x = std::max(b, i * d); x < std::min(L.width - b, (i + 1) * d); ++x) {
          const float g2 = L.grad_sq[static_cast<size_t>(y) * L.width + x];
          const float t = th[static_cast<size_t>(y / options.threshold_block) * nbx + x / options.threshold_block];
          if (g2 > t * t && g2 > best) {
            best = g2;
            best_px = Eigen::Vector2i(x, y);
          }
        }
      if (best_px.x() >= 0) out.pixels.push_back(best_px);
    }
  return out;
}

}  // namespace dsmloop
