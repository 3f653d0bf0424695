#include "dsmloop/system/window_rule.h"

#include <cmath>

namespace dsmloop {

size_t keyframeToDrop(const std::vector<Vec3>& centres, const Vec3& newest) {
  double best = 1e300;
  size_t drop = 0;
  for (size_t i = 0; i < centres.size(); ++i) {
    double sum = 0;
    for (size_t j = 0; j < centres.size(); ++j)
      if (j != i) sum += 1.0 / (1e-5 + (centres[i] - centres[j]).norm());
    const double score = -std::sqrt((centres[i] - newest).norm()) * sum;
    if (score < best) {
      best = score;
      drop = i;
    }
  }
  return drop;
}

}  // namespace dsmloop
