#include <gtest/gtest.h>

#include <random>

#include "dsmloop/geometry/se3.h"

namespace dsmloop {
namespace {

TEST(SE3, ExpLogRoundTrip) {
  std::mt19937 rng(42);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 200; ++i) {
    Vec6 xi;
    for (int k = 0; k < 6; ++k) xi[k] = n(rng);
    if (xi.tail<3>().norm() > 3.0) xi.tail<3>() *= 3.0 / xi.tail<3>().norm();
    const Vec6 back = SE3::exp(xi).log();
    EXPECT_LT((back - xi).norm(), 1e-9) << xi.transpose();
  }
}

}  // namespace
}  // namespace dsmloop
