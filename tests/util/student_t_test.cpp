#include <gtest/gtest.h>

#include <cmath>
#include <algorithm>
#include <cstdio>
#include <random>

#include "dsmloop/util/student_t.h"

namespace dsmloop {
namespace {

std::vector<float> sampleT(double nu, double sigma, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::student_t_distribution<double> t(nu);
  std::vector<float> x(static_cast<size_t>(n));
  for (float& v : x) v = static_cast<float>(sigma * t(rng));
  return x;
}

TEST(StudentT, SpecialFunctionsMatchKnownValues) {
  // psi(1) = -Euler's gamma, psi(1/2) = -gamma - 2 log 2, psi(10) = H_9 - gamma.
  const double g = 0.57721566490153286;
  EXPECT_NEAR(digamma(1.0), -g, 1e-10);
  EXPECT_NEAR(digamma(0.5), -g - 2 * std::log(2.0), 1e-10);
  double h9 = 0;
  for (int k = 1; k <= 9; ++k) h9 += 1.0 / k;
  EXPECT_NEAR(digamma(10.0), h9 - g, 1e-10);
  // I_x(1, 1) = x; I_x(a, 1) = x^a; I_x(1, b) = 1 - (1 - x)^b; symmetry I_x(a, b) = 1 - I_{1-x}(b, a).
  EXPECT_NEAR(incompleteBeta(0.3, 1, 1), 0.3, 1e-12);
  EXPECT_NEAR(incompleteBeta(0.7, 2.5, 1), std::pow(0.7, 2.5), 1e-12);
  EXPECT_NEAR(incompleteBeta(0.2, 1, 3.5), 1 - std::pow(0.8, 3.5), 1e-12);
  EXPECT_NEAR(incompleteBeta(0.35, 2.2, 4.1), 1 - incompleteBeta(0.65, 4.1, 2.2), 1e-12);
}

TEST(StudentT, QuantilesMatchTables) {
  // Two-sided tables of Student's t: t_{0.975}(5) = 2.5706, t_{0.95}(10) = 1.8125,
  // t_{0.995}(3) = 5.8409; nu = 1 is Cauchy: tan(pi (p - 1/2)); nu large: the normal's 1.6449.
  EXPECT_NEAR(StudentT({5, 1}).quantile(0.975), 2.5706, 1e-4);
  EXPECT_NEAR(StudentT({10, 1}).quantile(0.95), 1.8125, 1e-4);
  EXPECT_NEAR(StudentT({3, 1}).quantile(0.995), 5.8409, 1e-4);
  EXPECT_NEAR(StudentT({1, 1}).quantile(0.95), std::tan(3.14159265358979 * 0.45), 1e-8);
  EXPECT_NEAR(StudentT({1e7, 1}).quantile(0.95), 1.6449, 1e-4);
  // Scale, symmetry, and the CDF inverts the quantile.
  const StudentT d{4.3, 7.5};
  EXPECT_NEAR(d.quantile(0.9), 7.5 * StudentT({4.3, 1}).quantile(0.9), 1e-9);
  EXPECT_NEAR(d.quantile(0.1), -d.quantile(0.9), 1e-9);
  for (double p : {0.01, 0.3, 0.5, 0.77, 0.999}) EXPECT_NEAR(d.cdf(d.quantile(p)), p, 1e-10) << p;
}

TEST(StudentT, DensityIntegratesToOneAndCdfIsItsIntegral) {
  const StudentT d{3.0, 2.0};
  double sum = 0, partial = 0;
  const double h = 1e-3;
  for (double x = -2000; x < 2000; x += h) {
    const double f = d.pdf(x + 0.5 * h) * h;
    sum += f;
    if (x + h <= 1.7) partial += f;
  }
  EXPECT_NEAR(sum, 1.0, 1e-4);
  EXPECT_NEAR(partial, d.cdf(1.7), 1e-4);
}

TEST(StudentT, WeightAndEnergyAreTheClosedForms) {
  const StudentT d{5.0, 7.5};
  for (double x : {0.0, 1.0, -7.5, 20.0, 200.0}) {
    const double s = x / 7.5;
    EXPECT_NEAR(d.weight(x), 6.0 / (5.0 + s * s), 1e-12);
    EXPECT_NEAR(d.energy(x), 7.5 * 7.5 * 6.0 * std::log(1 + s * s / 5.0), 1e-9);
    // The energy's derivative is 2 x weight(x) (what an IRLS step minimises).
    const double h = 1e-5;
    EXPECT_NEAR((d.energy(x + h) - d.energy(x - h)) / (2 * h), 2 * x * d.weight(x), 1e-5 * (1 + std::abs(x)));
    // The energy is the negative log-density up to a constant, scaled by 2 sigma^2.
    EXPECT_NEAR(d.energy(x) - d.energy(0), -2 * 7.5 * 7.5 * (d.logPdf(x) - d.logPdf(0)), 1e-8);
  }
  EXPECT_NEAR(d.weight(0), 1.2, 1e-12);
}

TEST(StudentT, FitRecoversDegreesOfFreedomAndScale) {
  for (const auto& [nu, sigma] : std::vector<std::pair<double, double>>{{2.5, 3.0}, {5.0, 7.5}, {12.0, 5.0}}) {
    const std::vector<float> x = sampleT(nu, sigma, 40000, 7);
    const StudentTFit f = fitStudentT(x);
    ASSERT_TRUE(f.ok);
    std::printf("t(%.1f, %.1f): fitted nu %.3f sigma %.3f in %d iterations\n", nu, sigma, f.dist.nu, f.dist.sigma, f.iterations);
    EXPECT_TRUE(f.converged) << f.iterations;
    EXPECT_NEAR(f.dist.nu, nu, 0.12 * nu) << "sigma " << sigma;
    EXPECT_NEAR(f.dist.sigma, sigma, 0.04 * sigma) << "nu " << nu;
  }
  // A normal sample: nu goes high.
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 4);
  std::vector<float> x(20000);
  for (float& v : x) v = static_cast<float>(n(rng));
  const StudentTFit f = fitStudentT(x);
  std::printf("normal(4): fitted nu %.1f sigma %.3f in %d iterations\n", f.dist.nu, f.dist.sigma, f.iterations);
  EXPECT_GT(f.dist.nu, 30);
  EXPECT_NEAR(f.dist.sigma, 4.0, 0.15);
}

TEST(StudentT, OutlierPartKeepsTheFitWithOutliersMixedIn) {
  // 8 % gross outliers, uniform over the grey-level range: without the outlier part they drag
  // nu down and sigma up; with it the t part is recovered.
  std::vector<float> x = sampleT(5.0, 7.5, 36800, 11);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-255, 255);
  for (int i = 0; i < 3200; ++i) x.push_back(static_cast<float>(u(rng)));
  std::shuffle(x.begin(), x.end(), rng);
  StudentTFitOptions o;
  const StudentTFit plain = fitStudentT(x, o);
  o.outlier_range = 255;
  const StudentTFit mix = fitStudentT(x, o);
  ASSERT_TRUE(plain.ok && mix.ok);
  std::printf("8 %% outliers: plain nu %.2f sigma %.2f; with the outlier part nu %.2f sigma %.2f share %.3f (%d iterations)\n",
              plain.dist.nu, plain.dist.sigma, mix.dist.nu, mix.dist.sigma, mix.inlier_share, mix.iterations);
  EXPECT_NEAR(mix.dist.nu, 5.0, 0.8);
  EXPECT_NEAR(mix.dist.sigma, 7.5, 0.4);
  EXPECT_NEAR(mix.inlier_share, 0.92, 0.015);
  EXPECT_LT(plain.dist.nu, 3.5);  // the outliers are visible in the plain fit
}

TEST(StudentT, DegenerateSamplesAreRefused) {
  EXPECT_FALSE(fitStudentT(std::vector<float>(5, 1.0f)).ok);
  EXPECT_FALSE(fitStudentT(std::vector<float>(100, 0.0f)).ok);
  const StudentTFit f = fitStudentT(std::vector<float>(3, 2.0f), {}, StudentT{6, 9});
  EXPECT_EQ(f.dist.nu, 6);
  EXPECT_EQ(f.dist.sigma, 9);
}

}  // namespace
}  // namespace dsmloop
