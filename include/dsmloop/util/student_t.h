#pragma once
// Student's t-distribution centred at 0 (scale sigma, nu degrees of freedom) as the model of
// photometric residuals: its density, CDF and quantile, the IRLS weight and robust energy it
// implies, and a maximum-likelihood fit from samples.
//
// The fit is an EM (ECME, Liu and Rubin 1995; the scale step parameter-expanded) over a two-part mixture: the t-distribution and,
// optionally, a uniform outlier part over [-R, R] (occlusions, specular spots, points that are
// simply wrong). Without the outlier part a few gross outliers pull nu down and sigma up; with
// it the t part describes the residuals of the points that fit. The location is held at 0 (a
// photometric residual of a right pose has no offset once the affine brightness is fitted; DSM
// holds it at 0 too).
#include <cstddef>
#include <vector>

namespace dsmloop {

struct StudentT {
  double nu = 5.0;     ///< degrees of freedom (> 0; large: a normal distribution)
  double sigma = 7.5;  ///< scale (> 0)

  double logPdf(double x) const;
  double pdf(double x) const;
  double cdf(double x) const;
  /// The x with cdf(x) = p, p in (0, 1).
  double quantile(double p) const;
  /// IRLS weight of a residual: (nu + 1) / (nu + (x / sigma)^2), 1 + 1/nu at 0, towards 0 in the tails.
  double weight(double x) const { const double s = x / sigma; return (nu + 1.0) / (nu + s * s); }
  /// Robust energy in the units of a squared residual: sigma^2 (nu + 1) log(1 + x^2 / (nu sigma^2)).
  /// Its derivative is 2 x weight(x) (the IRLS step minimises it); near 0 it is x^2 (nu + 1) / nu.
  double energy(double x) const;
};

struct StudentTFitOptions {
  int max_iterations = 100;
  double tolerance = 1e-4;       ///< stop when nu and sigma change by less than this share
  double nu_min = 0.5, nu_max = 200.0;
  /// Half-width R of the uniform outlier part; 0: no outlier part (every sample is the t's).
  double outlier_range = 0.0;
  double initial_inlier_share = 0.9;  ///< start of the t part's share with the outlier part
};

struct StudentTFit {
  StudentT dist;
  double inlier_share = 1.0;  ///< the t part's weight in the mixture (1 without the outlier part)
  int iterations = 0;
  bool converged = false;
  bool ok = false;            ///< false with fewer than 10 samples or a degenerate sample (dist is then `start`)
};

/// Fits nu and sigma to `x` by maximum likelihood, starting from `start` (sigma of the start is
/// replaced by 1.4826 times the samples' median absolute value when that is positive).
StudentTFit fitStudentT(const std::vector<float>& x, const StudentTFitOptions& options = {}, const StudentT& start = {});

/// Keeps at most `max_n` of the samples, evenly spaced (every k-th from the first): a fit to such a
/// subsample is as good (nu and sigma within a few %) and costs less.
void evenSubsample(std::vector<float>& samples, size_t max_n);

/// Digamma function psi(x) for x > 0 (exposed for tests).
double digamma(double x);
/// Regularised incomplete beta function I_x(a, b), x in [0, 1], a, b > 0 (exposed for tests).
double incompleteBeta(double x, double a, double b);

}  // namespace dsmloop
