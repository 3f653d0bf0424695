#pragma once
// Windowed photometric bundle adjustment: keyframe poses, affine brightness (a, b) and point
// inverse depths, Gauss-Newton/Levenberg-Marquardt with the Schur complement on the depths.
// Huber (or Student's t) weights times gradient-dependent weights; observations with a large residual are dropped,
// points seen well by no other keyframe are flagged as outliers. Optionally coarse to fine (DSM):
// a few iterations on coarser pyramid levels first (`coarse_levels`, off by default).
#include <string>
#include <vector>

#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/util/options.h"
#include "dsmloop/util/student_t.h"

namespace dsmloop {

struct BundleAdjustmentOptions {
  int iterations = 4;
  double huber_px = 9.0;
  double outlier_rms = 16.0;    ///< observation RMS residual above which it is dropped
  double affine_prior_a = 1e4;  ///< prior weight on a (per keyframe; large with exposure times)
  double affine_prior_b = 1.0;  ///< prior weight on b
  double gradient_weight_c = 50.0;  ///< w = c^2 / (c^2 + |grad|^2)
  double min_relative_decrease = 1e-3;  ///< stop when a step lowers the energy by less than this share
  int later_attempts = 2;           ///< damping retries per iteration after the first (5 on the first)
  int coarse_levels = 0;            ///< pyramid levels above 0 optimised first, coarsest first (DSM: 2)
  int coarse_iterations = 2;        ///< LM iterations at each of those levels
  /// Self-calibration of the focal lengths: weight of the prior on c, the log of their scale
  /// relative to the given calibration (energy += focal_prior * c^2, in the energy's units:
  /// grey levels squared; 0: not estimated). Only with a caller that passes the scale
  /// (bundleAdjust's focal_log_scale; the System does). The focal lengths are observable when
  /// the camera turns; the prior holds them near the given ones where it does not.
  double focal_prior = 3e7;
  /// c is held in a window whose marginal information on it (BundleAdjustmentReport::
  /// focal_information) is below this (0: never held).
  double focal_min_information = 0.0;
  /// Robust model: "huber" (huber_px, observations with an RMS energy above outlier_rms are
  /// dropped) or "tdist" (DSM: a Student's t per target keyframe, fitted to the gradient-weighted
  /// residuals of the observations into it in the first call it is a target of and kept in the
  /// keyframe, Keyframe::residual_t; coarse levels fitted in every call; IRLS weights from it; an
  /// observation is dropped when more than max_bad_share of its pixels lie beyond the t's
  /// inlier_percentile quantile). Only bundleAdjust has tdist (the Ceres solver is Huber only).
  std::string robust = "huber";
  double inlier_percentile = 0.95;
  double max_bad_share = 0.3;

  template <class V>
  void visit(V& v) {
    v("iterations", iterations); v("huber_px", huber_px); v("outlier_rms", outlier_rms);
    v("affine_prior_a", affine_prior_a); v("affine_prior_b", affine_prior_b);
    v("gradient_weight_c", gradient_weight_c); v("min_relative_decrease", min_relative_decrease);
    v("later_attempts", later_attempts); v("coarse_levels", coarse_levels); v("coarse_iterations", coarse_iterations);
    v("focal_prior", focal_prior); v("focal_min_information", focal_min_information);
    v("robust", robust); v("inlier_percentile", inlier_percentile); v("max_bad_share", max_bad_share);
  }
  void check() const {
    requireOption(iterations >= 1, "ba.iterations", "must be >= 1");
    requireOption(huber_px > 0, "ba.huber_px", "must be > 0");
    requireOption(outlier_rms > 0, "ba.outlier_rms", "must be > 0");
    requireOption(affine_prior_a >= 0 && affine_prior_b >= 0, "ba.affine_prior", "must be >= 0");
    requireOption(gradient_weight_c > 0, "ba.gradient_weight_c", "must be > 0");
    requireOption(min_relative_decrease >= 0 && min_relative_decrease < 1, "ba.min_relative_decrease", "must be in [0, 1)");
    requireOption(later_attempts >= 1 && later_attempts <= 10, "ba.later_attempts", "must be in [1, 10]");
    requireOption(coarse_levels >= 0 && coarse_levels <= 4, "ba.coarse_levels", "must be in [0, 4]");
    requireOption(coarse_iterations >= 1, "ba.coarse_iterations", "must be >= 1");
    requireOption(focal_prior >= 0, "ba.focal_prior", "must be >= 0");
    requireOption(focal_min_information >= 0, "ba.focal_min_information", "must be >= 0");
    requireOption(robust == "huber" || robust == "tdist", "ba.robust", "must be huber or tdist");
    requireOption(inlier_percentile > 0.5 && inlier_percentile < 1, "ba.inlier_percentile", "must be in (0.5, 1)");
    requireOption(max_bad_share > 0 && max_bad_share <= 1, "ba.max_bad_share", "must be in (0, 1]");
  }
};

struct BundleAdjustmentReport {
  int iterations = 0;
  double initial_rms = 0, final_rms = 0;
  /// The minimised energy (robust, gradient-weighted, with the affine priors) over the
  /// observations kept at the initial state, at the start and at the end (with coarse levels:
  /// initial_* at the coarsest level, final_* and residuals at level 0).
  double initial_energy = 0, final_energy = 0;
  int residuals = 0;
  int points = 0;
  int outliers_removed = 0;
  int passes = 0;  ///< evaluations of all observations (the cost unit)
  double focal_information = 0;  ///< with the focal variable: its marginal information in the window at the start
  /// robust tdist: the t of each keyframe of the window (at level 0; fitted in this call or kept from an earlier one)
  std::vector<StudentT> tdist;
};

/// Residuals of one observation (a point of `host` seen in `target`) and their Jacobians, as the
/// BA linearises them (for tests). Rows are the pattern pixels; columns of J_host / J_target are
/// the frame's 6 pose parameters (left perturbation of T_cam_world, T_cw <- SE3::exp(delta) * T_cw,
/// [rho, omega]) then its affine a and b (additive). The geometric part of row k is the image
/// gradient at pattern pixel k through the projection Jacobian of the point centre (the pattern
/// moves rigidly with the centre). valid is false when the point leaves the target image.
struct ObservationJacobian {
  bool valid = false;
  double residuals[kPatternSize] = {};
  double energy = 0;  ///< the BA's (Huber, gradient-weighted) energy of the observation
  double sum_sq = 0;  ///< sum of squared residuals, as the BA computes it
  double grad_weight[kPatternSize] = {};  ///< the gradient-dependent weight of each residual
  Eigen::Matrix<double, kPatternSize, 8> J_host = Eigen::Matrix<double, kPatternSize, 8>::Zero();
  Eigen::Matrix<double, kPatternSize, 8> J_target = Eigen::Matrix<double, kPatternSize, 8>::Zero();
  Eigen::Matrix<double, kPatternSize, 1> J_idepth = Eigen::Matrix<double, kPatternSize, 1>::Zero();
  /// With respect to c, the log of a common scale of fx and fy (the focal self-calibration).
  Eigen::Matrix<double, kPatternSize, 1> J_focal = Eigen::Matrix<double, kPatternSize, 1>::Zero();
};

/// The BA's linearisation of one observation at the keyframes' current poses and light.
ObservationJacobian observationJacobian(const MapPoint& p, const Keyframe& host, const Keyframe& target,
                                        const PinholeCamera& cam, const BundleAdjustmentOptions& options);
/// The same at given states: the host's and target's poses and light, and the point's inverse
/// depth (the images and exposures are the keyframes').
ObservationJacobian observationJacobian(const MapPoint& p, double idepth, const Keyframe& host, const SE3& T_world_host,
                                        const AffineLight& light_host, const Keyframe& target, const SE3& T_world_target,
                                        const AffineLight& light_target, const PinholeCamera& cam,
                                        const BundleAdjustmentOptions& options);

/// Optimises the keyframes in `window` (those with fixed == true keep their pose and light) and
/// the points they host. Every keyframe in `window` serves as a target for every point. The last
/// `targets_only` keyframes of `window` (fixed ones) are targets only: their points are left out.
/// With `focal_log_scale` (in: the current estimate, out: the optimised one) and
/// options.focal_prior > 0 the focal lengths are optimised too: fx and fy of `cam` times
/// exp(*focal_log_scale), the principal point as given.
BundleAdjustmentReport bundleAdjust(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                    const BundleAdjustmentOptions& options, size_t targets_only = 0,
                                    double* focal_log_scale = nullptr);

}  // namespace dsmloop
