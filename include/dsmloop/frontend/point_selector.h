#pragma once
// DSM/DSO-style point selection: on a grid of cells, the pixel with the largest gradient above an
// adaptive per-block threshold. Cells that hold a corner (given by the caller) get no plain point.
#include <Eigen/Core>
#include <vector>

#include "dsmloop/image/pyramid.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct PointSelectorOptions {
  int target_points = 2000;      ///< wanted points at the full resolution
  int threshold_block = 32;      ///< block size (px) of the adaptive gradient threshold
  double threshold_add = 7.0;    ///< threshold = median |gradient| of the block + this
  double min_gradient = 4.0;     ///< absolute lower bound on |gradient|
  int border = 4;                ///< pixels left out at the image border

  template <class V>
  void visit(V& v) {
    v("target_points", target_points); v("threshold_block", threshold_block);
    v("threshold_add", threshold_add); v("min_gradient", min_gradient); v("border", border);
  }
  void check() const {
    requireOption(target_points >= 50, "selector.target_points", "must be >= 50");
    requireOption(threshold_block >= 8, "selector.threshold_block", "must be >= 8");
    requireOption(threshold_add >= 0, "selector.threshold_add", "must be >= 0");
    requireOption(min_gradient >= 0, "selector.min_gradient", "must be >= 0");
    requireOption(border >= 2, "selector.border", "must be >= 2");
  }
};

struct SelectedPoints {
  std::vector<Eigen::Vector2i> pixels;
  int cell_size = 0;  ///< grid cell size finally used (px)
};

/// Grid cell size that gives about `target_points` cells on a w x h image.
int selectionCellSize(int width, int height, int target_points);

/// Selects points on level 0 of `pyr`. `occupied(x, y)` returns true for pixels whose cell
/// already holds a corner; pass an empty vector of corner pixels when there are none.
SelectedPoints selectPoints(const ImagePyramid& pyr, const PointSelectorOptions& options,
                            const std::vector<Eigen::Vector2f>& corner_pixels, int cell_size);

}  // namespace dsmloop
