#pragma once
// Umeyama's closed-form least-squares alignment of two point sets (Umeyama 1991, "Least-squares
// estimation of transformation parameters between two point patterns"): the similarity (or rigid
// transform) S_b_a minimising sum_i |b_i - S_b_a * a_i|^2. Same conventions as evo's
// geometry.umeyama_alignment (covariances divided by n, reflection fixed on the last singular value).
#include <vector>

#include "dsmloop/geometry/sim3.h"

namespace dsmloop {

struct UmeyamaResult {
  Sim3 S_b_a;               ///< scale() == 1 when estimated without scale
  double rmse = 0.0;        ///< sqrt(mean |b_i - S_b_a * a_i|^2) after alignment
  bool degenerate = false;  ///< the points do not span a plane: the rotation is not unique
};

/// Aligns a onto b. with_scale = false estimates a rigid transform (scale 1).
/// Throws std::invalid_argument when the sizes differ or there are no points, and InputError when
/// scale is requested but all points of a coincide (the scale is undefined).
UmeyamaResult umeyamaAlignment(const std::vector<Vec3>& a, const std::vector<Vec3>& b, bool with_scale);

}  // namespace dsmloop
