#pragma once
// Repeatable corners for the point selection ("DSM-corner") and ORB features for loop verification.
//
// extractCorners(): FAST corners on a grey keyframe image, at most one per grid cell (the best by
// Shi-Tomasi or Harris score), with an oriented 256-bit ORB descriptor each. The point selection
// takes these as the first point of their cell and puts no gradient point into an occupied cell.
//
// extractOrbFeatures(): plain multi-scale cv::ORB features of a whole image (for training the
// vocabulary densely and for verification of loop candidates).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/util/options.h"

namespace dsmloop {

/// A 256-bit ORB descriptor as four 64-bit words (byte order of the cv::Mat row kept).
using OrbDescriptor = std::array<uint64_t, 4>;

inline int hammingDistance(const OrbDescriptor& a, const OrbDescriptor& b) {
  return __builtin_popcountll(a[0] ^ b[0]) + __builtin_popcountll(a[1] ^ b[1]) +
         __builtin_popcountll(a[2] ^ b[2]) + __builtin_popcountll(a[3] ^ b[3]);
}

/// Copies row `row` of a CV_8U descriptor matrix with 32 columns.
OrbDescriptor descriptorFromMat(const cv::Mat& descriptors, int row);
/// The descriptors as an N x 32 CV_8U matrix (for cv::BFMatcher and friends).
cv::Mat descriptorsToMat(const std::vector<OrbDescriptor>& descriptors);

struct CornerOptions {
  int cell_px = 32;               ///< grid cell size in pixels (same grid as the gradient selection)
  int fast_threshold = 12;        ///< FAST intensity threshold
  std::string score = "shi_tomasi";  ///< shi_tomasi | harris: which score ranks corners in a cell
  double min_score = 60.0;        ///< minimum score (shi_tomasi: min eigenvalue of the 7x7 structure
                                  ///< tensor, grey levels^2 per pixel; harris: det - 0.04 tr^2 of
                                  ///< it, grey levels^4)
  double max_cell_share = 0.5;    ///< at most this share of the cells get a corner (best first)
  int border_px = 20;             ///< no corners closer than this to the image border (>= 16 for
                                  ///< the ORB patch; ORB would drop them otherwise)
  double min_distance_px = 4.0;   ///< corners of neighbouring cells at least this far apart

  template <class V>
  void visit(V& v) {
    v("cell_px", cell_px); v("fast_threshold", fast_threshold); v("score", score);
    v("min_score", min_score); v("max_cell_share", max_cell_share); v("border_px", border_px);
    v("min_distance_px", min_distance_px);
  }
  void check() const;
};

/// One selected corner.
struct Corner {
  cv::Point2f px;          ///< pixel position (level 0)
  int cell = -1;           ///< grid cell index: cy * cells_x + cx (-1 for whole-image features)
  float score = 0;         ///< ranking score (see CornerOptions::score)
  float angle_deg = 0;     ///< ORB orientation (intensity centroid), degrees in [0, 360)
  int octave = 0;          ///< pyramid level the feature was detected on
  float size = 31;         ///< patch diameter at level 0 (ORB keypoint size)
  OrbDescriptor descriptor{};
};

struct CornerSet {
  int cells_x = 0, cells_y = 0;
  std::vector<Corner> corners;  ///< sorted by cell index
  std::vector<int> cell_corner; ///< per cell: index into corners, or -1 when the cell has none

  int numCells() const { return cells_x * cells_y; }
  /// The corner of cell (cx, cy), or nullptr.
  const Corner* cornerInCell(int cx, int cy) const {
    const int i = cell_corner[static_cast<size_t>(cy * cells_x + cx)];
    return i < 0 ? nullptr : &corners[static_cast<size_t>(i)];
  }
  std::vector<OrbDescriptor> descriptors() const;
};

/// Corners of a grey CV_8U image (throws InputError for an empty or non-8U-grey image).
/// Deterministic: the same image and options give the same corners.
CornerSet extractCorners(const cv::Mat& grey, const CornerOptions& options = {});

struct OrbFeatureOptions {
  int num_features = 1000;
  double scale_factor = 1.2;
  int levels = 8;
  int fast_threshold = 20;

  template <class V>
  void visit(V& v) {
    v("num_features", num_features); v("scale_factor", scale_factor); v("levels", levels);
    v("fast_threshold", fast_threshold);
  }
  void check() const;
};

/// Multi-scale oriented ORB features (cv::ORB) of a whole grey image; cell = -1, score = the
/// Harris response OpenCV ranks with. Deterministic.
std::vector<Corner> extractOrbFeatures(const cv::Mat& grey, const OrbFeatureOptions& options = {});

}  // namespace dsmloop
