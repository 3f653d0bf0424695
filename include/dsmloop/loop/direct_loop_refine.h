#pragma once
// Direct (photometric) refinement of a verified loop's Sim(3).
//
// Verification (sim3_verify.h) measures the loop from 30-100 ORB corners; their pixels are good to
// about a pixel and their depths to a few percent, so the loop's translation is off by 1-5 % of
// its length (measured on the rendered EuRoC-trajectory rooms, docs/BENCHMARKS.md) while the map's
// own relative poses are good to a few tenths of a percent. A pose graph that trusts such a loop
// bends a map that had hardly drifted. This step re-measures the loop the way the odometry measures
// everything: direct image alignment (the frame tracker, SE(3) + affine brightness, coarse to fine)
// of the match keyframe's map points into the query image, starting from the corners' Sim(3);
// the same the other way (query points into the match image) as a check; the scale from the
// depths of the query's points against the match's points at the same pixels (median ratio).
// The result replaces the corners' Sim(3) only when both alignments converge, agree with each
// other, and stay near the corners' estimate; otherwise the caller keeps the corners' one.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/frontend/tracker.h"
#include "dsmloop/geometry/sim3.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

/// One keyframe's side: its image as tracked and its map points (pixel, inverse depth in this
/// keyframe's map units).
struct DirectLoopSide {
  PinholeCamera camera;
  cv::Mat image;  ///< CV_8U or CV_32F, the undistorted image the map was built on
  std::vector<ReferencePoint> points;
};

struct DirectLoopOptions {
  bool enabled = true;  ///< off: loops keep the corners' Sim(3)
  /// The frame tracker's settings for both alignments (its own lost tests apply: RMSE, inlier share).
  TrackerOptions tracker;
  /// Each alignment must explain at least this share of the reference points still in view
  /// (a converged fit on the same scene explains most of them; the tracker's own test is looser).
  double min_explained = 0.6;
  /// The two alignments (match -> query and query -> match) must agree: rotation (degrees) and
  /// the direction of the translation (degrees; only when the baseline is at least
  /// `min_baseline` of the depth).
  double max_rotation_disagreement_deg = 1.0;
  double max_direction_disagreement_deg = 10.0;
  /// The refined loop may differ from the corners' by at most this: rotation (degrees),
  /// translation (share of the match keyframe's median depth), scale (relative).
  double max_rotation_change_deg = 3.0;
  double max_translation_change = 0.15;
  double max_scale_change = 0.15;
  /// Baseline (share of the depth) below which the direction check is skipped.
  double min_baseline = 0.05;
  /// Scale from depths: a query point projected into the match image pairs with a match point
  /// within this many pixels; at least `min_scale_pairs` pairs, and their ratios must agree
  /// (median absolute deviation / median below `max_scale_spread`).
  double scale_pair_px = 2.0;
  int min_scale_pairs = 20;
  double max_scale_spread = 0.1;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled); v("tracker", tracker); v("min_explained", min_explained);
    v("max_rotation_disagreement_deg", max_rotation_disagreement_deg);
    v("max_direction_disagreement_deg", max_direction_disagreement_deg);
    v("max_rotation_change_deg", max_rotation_change_deg); v("max_translation_change", max_translation_change);
    v("max_scale_change", max_scale_change); v("min_baseline", min_baseline); v("scale_pair_px", scale_pair_px);
    v("min_scale_pairs", min_scale_pairs); v("max_scale_spread", max_scale_spread);
  }
  void check() const;
};

struct DirectLoopResult {
  bool ok = false;
  /// "" when ok, else: bad_input, lost_match_to_query, lost_query_to_match (an alignment did not
  /// converge or explains too little), disagree (the two alignments), scale (too few or
  /// inconsistent depth pairs), moved (too far from the corners' Sim(3)).
  std::string reason;
  Sim3 S_match_query;            ///< x_match = S * x_query; the input when !ok
  double explained_query = 0;    ///< share explained by the match -> query alignment
  double explained_match = 0;    ///< ... by the query -> match alignment
  int scale_pairs = 0;
  double scale_spread = 0;       ///< median absolute deviation / median of the pairs' depth ratios
};

/// Refines `S_init` (x_match = S_init * x_query, e.g. verifyLoop's result). Deterministic.
DirectLoopResult refineLoopDirect(const DirectLoopSide& query, const DirectLoopSide& match, const Sim3& S_init,
                                  const DirectLoopOptions& options);

/// Median depth of a side's points (1 when it has none).
double medianPointDepth(const DirectLoopSide& side);

}  // namespace dsmloop
