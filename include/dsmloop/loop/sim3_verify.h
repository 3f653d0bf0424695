#pragma once
// Geometric verification of a loop candidate: the relative Sim(3) between two keyframes, each with
// its own map scale (monocular maps drift in scale, so a loop closes a similarity, not a rigid
// motion). Method (docs/loop.md, "Verification"):
//   1. ORB matches through the vocabulary's direct index, ratio test, orientation consistency;
//   2. PnP RANSAC both ways (query points with depth -> match pixels, match points -> query
//      pixels); the two rotations must agree; the scale is the median ratio of the depths of the
//      PnP inliers that have a depth on both sides;
//   3. more matches by projection through the Sim(3), in both directions;
//   4. robust Sim(3) refinement (Ceres, Huber): 3D-3D terms and reprojection terms both ways,
//      outliers dropped, solved again on the inliers;
//   5. accepted with enough inliers and a small mean residual.
// Deterministic for a given seed. This header is light: Ceres stays in src/loop/sim3_refine_ceres.cpp.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/place/matching.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

/// One keyframe's side of a loop candidate: its corners with ORB descriptors and, where the map
/// has one, the inverse depth of the corner in this keyframe's camera frame.
struct LoopView {
  PinholeCamera camera;                 ///< level-0 undistorted pinhole the map uses
  std::vector<Vec2> px;                 ///< corner pixels
  std::vector<OrbDescriptor> descriptors;
  std::vector<float> angle_deg;         ///< ORB orientation, degrees [0,360)
  std::vector<double> idepth;           ///< inverse depth (> 0) or 0 when unknown
  FeatureVector features;               ///< direct index of `descriptors` (Vocabulary::transform)

  size_t size() const { return px.size(); }
  /// The corner's 3D point in this camera frame (map units); only for idepth > 0.
  Vec3 point(size_t i) const { return camera.unproject(px[i]) / idepth[i]; }
};

/// The robust Sim(3) refinement. Residuals are in pixels (reprojection, both directions) and in
/// "pixel equivalents" for the 3D-3D term: |S * X_query - X_match| / (depth_rel_sigma * |X_match|),
/// i.e. one standard deviation of relative map depth error weighs as much as one pixel.
struct Sim3RefineOptions {
  /// Huber threshold (px). Corner positions are good to about a pixel and the map's depths add
  /// some more through the parallax; beyond 2 px a residual is treated as suspect (linear loss).
  double huber_px = 2.0;
  /// A correspondence is an inlier when each of its reprojection residuals is below this (px).
  /// ORB-SLAM gates at chi2(2 dof, 95 %) = 5.99 with sigma 1 px at level 0, sqrt = 2.45 px; we allow
  /// 3 px because our 3D points carry map depth errors, not only detection noise.
  double inlier_px = 3.0;
  /// Relative standard deviation of a map depth (DSM's activated points: a few percent).
  double depth_rel_sigma = 0.05;
  /// The 3D-3D term of an inlier must be below this many depth sigmas (3 sigma = 15 % depth).
  double inlier_depth_sigmas = 3.0;
  /// Levenberg-Marquardt iterations per solve (a 7-parameter problem converges in a handful).
  int max_iterations = 50;

  template <class V>
  void visit(V& v) {
    v("huber_px", huber_px); v("inlier_px", inlier_px); v("depth_rel_sigma", depth_rel_sigma);
    v("inlier_depth_sigmas", inlier_depth_sigmas); v("max_iterations", max_iterations);
  }
  void check() const;
};

/// One correspondence for refineSim3: the same scene point seen in both keyframes.
struct Sim3Correspondence {
  Vec2 px_query = Vec2::Zero(), px_match = Vec2::Zero();
  double idepth_query = 0, idepth_match = 0;  ///< > 0 where the map has a depth, else 0
};

struct Sim3RefineResult {
  bool ok = false;             ///< false: nothing usable (no terms, or the solver failed); true
                               ///< with inliers = 0 when nothing fits after the first solve
  Sim3 S_match_query;
  std::vector<bool> inlier;    ///< per correspondence, after the final solve
  int inliers = 0;
  double mean_residual_px = 0; ///< mean reprojection residual of the inliers (all their terms)
};

/// Robust Sim(3) refinement from S_init: a first solve over all correspondences (Huber), the
/// outliers (see Sim3RefineOptions) dropped, a second solve on the inliers, inliers classified
/// again. The scale is observable only if some correspondences have depth on both sides or there
/// are reprojection terms in both directions; the caller makes sure of that.
Sim3RefineResult refineSim3(const PinholeCamera& camera_query, const PinholeCamera& camera_match,
                            const std::vector<Sim3Correspondence>& correspondences,
                            const Sim3& S_init, const Sim3RefineOptions& options = {});

struct Sim3VerifyOptions {
  /// Descriptor matching through the direct index: ORB-SLAM's SearchByBoW for loops uses Hamming
  /// <= 50 (TH_LOW) and a ratio of 0.75.
  OrbMatchOptions orb{50, 0.75};
  /// Orientation consistency: histogram of (query angle - match angle) in this many bins
  /// (30 = 12 degrees each, as ORB-SLAM); 0 switches the check off. A true match set shares one
  /// in-plane rotation, wrong matches spread over all bins.
  int orientation_bins = 30;
  /// Matches in the `orientation_keep_bins` fullest bins are kept, a bin only if it holds at least
  /// `orientation_min_share` of the fullest one (ORB-SLAM: 3 bins, 10 %).
  int orientation_keep_bins = 3;
  double orientation_min_share = 0.1;
  /// Fewer ORB matches than this: not even worth a PnP (ORB-SLAM requires 20 BoW matches).
  int min_orb_matches = 20;
  /// PnP RANSAC per direction: a direction with fewer 3D-2D correspondences than
  /// `pnp_min_inliers` is skipped; one that is tried must reach that many inliers. 15 inliers of a
  /// minimal-set (P3P) hypothesis are very unlikely by chance with 4 px gates in a 640 x 480 image.
  int pnp_min_inliers = 15;
  /// RANSAC hypotheses (P3P on 3 random correspondences). 300 (as ORB-SLAM's Sim3Solver) find an
  /// all-inlier sample with probability > 0.999 at 30 % inliers; stops early once 0.999 is reached.
  int pnp_iterations = 300;
  /// PnP inlier gate (px): looser than the refinement's, the 3D points carry map depth errors.
  double pnp_inlier_px = 4.0;
  /// The two PnP rotations (R_match_query and R_query_match^-1) must agree to this (degrees).
  /// On a true loop both come from the same scene and agree to well under a degree; a chance
  /// agreement of two unrelated rotations within 5 degrees has probability ~1e-4.
  double max_rotation_disagreement_deg = 5.0;
  /// The scale is the median over PnP inliers with depth on both sides of
  /// depth(match map) / depth(query map, moved by the PnP pose). Needs this many such pairs...
  int min_scale_pairs = 5;
  /// ... agreeing: median absolute deviation / median below this (true pairs: ~ depth noise).
  double max_scale_spread = 0.15;
  /// Plausible scale range (match map units per query map unit): monocular drift around one loop
  /// rarely exceeds a factor of 3; 5 leaves room.
  double min_scale = 0.2, max_scale = 5.0;
  /// Projection matching: search radius (px) around the projection through the PnP Sim(3). Its
  /// error is about the PnP gate (4 px); ORB-SLAM's SearchBySim3 searches 7.5 px at level 0.
  double projection_radius_px = 8.0;
  /// Hamming gate of a projection match: looser than `orb` because the geometry already
  /// constrains the candidate (ORB-SLAM: TH_HIGH = 100 there; we keep 64 of 256 bits).
  int projection_max_distance = 64;
  /// Ratio of best to second best distance within the radius.
  double projection_ratio = 0.9;
  Sim3RefineOptions refine;
  /// Acceptance: at least this many Sim(3) inliers. ORB-SLAM closes a loop with >= 40 of ~1000
  /// features per keyframe; our keyframes carry ~80-170 grid corners (one per 32 px cell at most,
  /// docs/BENCHMARKS.md), so 30 consistent correspondences, each gated at 3 px in both images and
  /// 15 % in depth, are already far beyond chance.
  int min_inliers = 30;
  /// ... and a mean reprojection residual of the inliers of at most this (px). Inliers are gated
  /// at 3 px: a true Sim(3) leaves ~1 px of detection noise, a wrong one fitted to chance matches
  /// leaves residuals spread over the whole gate (mean ~2 px for a uniform spread in a 3 px disk).
  double max_mean_residual_px = 1.5;

  template <class V>
  void visit(V& v) {
    v("orb", orb); v("orientation_bins", orientation_bins);
    v("orientation_keep_bins", orientation_keep_bins); v("orientation_min_share", orientation_min_share);
    v("min_orb_matches", min_orb_matches); v("pnp_min_inliers", pnp_min_inliers);
    v("pnp_iterations", pnp_iterations); v("pnp_inlier_px", pnp_inlier_px);
    v("max_rotation_disagreement_deg", max_rotation_disagreement_deg);
    v("min_scale_pairs", min_scale_pairs); v("max_scale_spread", max_scale_spread);
    v("min_scale", min_scale); v("max_scale", max_scale);
    v("projection_radius_px", projection_radius_px); v("projection_max_distance", projection_max_distance);
    v("projection_ratio", projection_ratio); v("refine", refine); v("min_inliers", min_inliers);
    v("max_mean_residual_px", max_mean_residual_px);
  }
  void check() const;
};

struct Sim3VerifyResult {
  bool accepted = false;
  /// "" when accepted, else: bad_input, few_matches, few_depths (neither direction has enough
  /// 3D-2D correspondences for a PnP), pnp_query, pnp_match (a tried PnP found too few inliers),
  /// rotation (the two PnP rotations disagree), scale (too few pairs with depth on both sides,
  /// inconsistent or implausible), refine (the solver failed), few_inliers, residual.
  std::string reason;
  Sim3 S_match_query;          ///< x_match = S_match_query * x_query (camera frames, each in its own map scale)
  int orb_matches = 0;         ///< after the ratio and orientation checks
  int pnp_inliers_query = 0;   ///< query points -> match pixels (0 when skipped)
  int pnp_inliers_match = 0;   ///< match points -> query pixels (0 when skipped)
  int projection_matches = 0;  ///< pairs found by projection through the PnP Sim(3)
  int sim3_inliers = 0;
  double mean_residual_px = 0; ///< mean reprojection residual of the final inliers (both directions)
  double scale = 1;            ///< S_match_query.scale()
  double rotation_disagreement_deg = 0;  ///< between the two PnP rotations (0 when one was skipped)
  std::vector<std::pair<int, int>> inliers;  ///< (query index, match index)
};

/// Verifies a loop candidate (see the top of this file). Bad input (empty views, sizes that do
/// not agree, invalid cameras) returns accepted = false with reason "bad_input"; options are
/// checked (InputError). Deterministic: the same inputs and seed give bit-identical results.
Sim3VerifyResult verifyLoop(const LoopView& query, const LoopView& match, const Sim3VerifyOptions& options,
                            uint64_t seed = 0);

}  // namespace dsmloop
