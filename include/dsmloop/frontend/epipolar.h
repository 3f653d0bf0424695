#pragma once
// Depth search of a candidate point along its epipolar line in another image (DSO's "trace"):
// discrete search over the inverse-depth interval with the 8-pixel pattern, then a 1-D
// Gauss-Newton refinement; returns the new inverse-depth interval.
#include "dsmloop/geometry/se3.h"
#include "dsmloop/image/pyramid.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct EpipolarOptions {
  double max_residual = 14.0;   ///< per-pixel RMS residual a match may have (grey levels)
  double min_quality = 2.0;     ///< second-best / best energy ratio to accept a match
  double pixel_error = 1.0;     ///< localisation error along the line for gradients along it (px)
  double max_pixel_error = 10.0; ///< ... growing to this for an edge parallel to the line (px)
  double max_search_px = 400.0; ///< longest line segment searched, sampled every pixel (px)
  double idepth_max = 10.0;     ///< upper end of an unbounded interval (1 / nearest depth)

  template <class V>
  void visit(V& v) {
    v("max_residual", max_residual); v("min_quality", min_quality); v("pixel_error", pixel_error);
    v("max_pixel_error", max_pixel_error);
    v("max_search_px", max_search_px); v("idepth_max", idepth_max);
  }
  void check() const {
    requireOption(max_residual > 0, "epipolar.max_residual", "must be > 0");
    requireOption(min_quality >= 1, "epipolar.min_quality", "must be >= 1");
    requireOption(pixel_error > 0, "epipolar.pixel_error", "must be > 0");
    requireOption(max_pixel_error >= pixel_error, "epipolar.max_pixel_error", "must be >= pixel_error");
    requireOption(max_search_px >= 2, "epipolar.max_search_px", "must be >= 2");
    requireOption(idepth_max > 0, "epipolar.idepth_max", "must be > 0");
  }
};

enum class EpipolarStatus { Good, OutOfImage, Skipped, BadMatch, NoBaseline };

struct EpipolarResult {
  EpipolarStatus status = EpipolarStatus::Skipped;
  float idepth = 0, idepth_min = 0, idepth_max = 0;
  float u = 0, v = 0;       ///< matched pixel in the target
  float quality = 0;
  float energy = 0;         ///< RMS residual of the match
  float length_px = 0;      ///< length of the searched segment
  float pixel_error = 0;    ///< localisation error along the line assumed for the interval (px)
};

/// Searches `cand` (hosted in an image with camera `cam`) in `target`, given T_target_host and
/// the affine brightness transfer I_t ~ alpha * I_h + beta.
EpipolarResult searchEpipolar(const CandidatePoint& cand, const PinholeCamera& cam, const PyramidLevel& target,
                              const SE3& T_target_host, float alpha, float beta, const EpipolarOptions& options);

/// Fills the pattern intensities and gradient weights of a candidate from its host image.
void initCandidate(CandidatePoint& c, const PyramidLevel& host, float u, float v);

}  // namespace dsmloop
