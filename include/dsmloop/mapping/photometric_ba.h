#pragma once
// Windowed photometric bundle adjustment: keyframe poses, affine brightness (a, b) and point
// inverse depths, Gauss-Newton/Levenberg-Marquardt with the Schur complement on the depths.
// Huber weights times gradient-dependent weights; observations with a large residual are dropped,
// points seen well by no other keyframe are flagged as outliers.
#include <vector>

#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct BundleAdjustmentOptions {
  int iterations = 4;
  double huber_px = 9.0;
  double outlier_rms = 16.0;    ///< observation RMS residual above which it is dropped
  double affine_prior_a = 1e4;  ///< prior weight on a (per keyframe; large with exposure times)
  double affine_prior_b = 1.0;  ///< prior weight on b
  double gradient_weight_c = 50.0;  ///< w = c^2 / (c^2 + |grad|^2)

  template <class V>
  void visit(V& v) {
    v("iterations", iterations); v("huber_px", huber_px); v("outlier_rms", outlier_rms);
    v("affine_prior_a", affine_prior_a); v("affine_prior_b", affine_prior_b);
    v("gradient_weight_c", gradient_weight_c);
  }
  void check() const {
    requireOption(iterations >= 1, "ba.iterations", "must be >= 1");
    requireOption(huber_px > 0, "ba.huber_px", "must be > 0");
    requireOption(outlier_rms > 0, "ba.outlier_rms", "must be > 0");
    requireOption(affine_prior_a >= 0 && affine_prior_b >= 0, "ba.affine_prior", "must be >= 0");
    requireOption(gradient_weight_c > 0, "ba.gradient_weight_c", "must be > 0");
  }
};

struct BundleAdjustmentReport {
  int iterations = 0;
  double initial_rms = 0, final_rms = 0;
  int residuals = 0;
  int points = 0;
  int outliers_removed = 0;
};

/// Optimises the keyframes in `window` (those with fixed == true keep their pose and light) and
/// the points they host. Every keyframe in `window` serves as a target for every point.
BundleAdjustmentReport bundleAdjust(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                    const BundleAdjustmentOptions& options);

}  // namespace dsmloop
