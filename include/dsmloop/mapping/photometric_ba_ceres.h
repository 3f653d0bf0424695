#pragma once
// The windowed photometric BA of photometric_ba.h solved with Ceres (Levenberg-Marquardt, Schur
// complement on the inverse depths, analytic Jacobians from observationJacobian): the same
// variables, residuals, weights, outlier mask and priors, so that both solvers can be compared on
// the same problems (bench/ba_solver_bench.cpp). The system uses the hand-written one
// (docs/BENCHMARKS.md, "BA solver").
#include <vector>

#include "dsmloop/mapping/photometric_ba.h"

namespace dsmloop {

struct CeresBundleAdjustmentOptions {
  int threads = 1;
  bool dense_schur = true;  ///< DENSE_SCHUR (small windows) or SPARSE_SCHUR
  double function_tolerance = -1;  ///< Ceres's stop on the relative decrease; < 0: the BA's min_relative_decrease
};

/// As bundleAdjust (same arguments and meaning), solved by Ceres. Flags no outliers (the
/// comparison is of the solvers); rep.passes counts Ceres's residual evaluations.
BundleAdjustmentReport bundleAdjustCeres(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                         const BundleAdjustmentOptions& options, size_t targets_only = 0,
                                         const CeresBundleAdjustmentOptions& ceres_options = {});

}  // namespace dsmloop
