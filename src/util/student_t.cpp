#include "dsmloop/util/student_t.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dsmloop {

namespace {
constexpr double kPi = 3.14159265358979323846;

// Continued fraction of the incomplete beta function (modified Lentz), valid and fast for
// x < (a + 1) / (a + b + 2).
double betaContinuedFraction(double x, double a, double b) {
  constexpr double tiny = 1e-300;
  constexpr double eps = 1e-15;
  double c = 1.0;
  double d = 1.0 - (a + b) * x / (a + 1.0);
  if (std::abs(d) < tiny) d = tiny;
  d = 1.0 / d;
  double f = d;
  for (int m = 1; m <= 500; ++m) {
    const double dm = static_cast<double>(m);
    // Even step: d_{2m} = m (b - m) x / ((a + 2m - 1)(a + 2m)).
    double num = dm * (b - dm) * x / ((a + 2 * dm - 1) * (a + 2 * dm));
    d = 1.0 + num * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + num / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    f *= d * c;
    // Odd step: d_{2m+1} = -(a + m)(a + b + m) x / ((a + 2m)(a + 2m + 1)).
    num = -(a + dm) * (a + b + dm) * x / ((a + 2 * dm) * (a + 2 * dm + 1));
    d = 1.0 + num * d;
    if (std::abs(d) < tiny) d = tiny;
    c = 1.0 + num / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    f *= delta;
    if (std::abs(delta - 1.0) < eps) break;
  }
  return f;
}

}  // namespace

double digamma(double x) {
  double r = 0.0;
  while (x < 6.0) {
    r -= 1.0 / x;
    x += 1.0;
  }
  const double f = 1.0 / (x * x);
  // Asymptotic series: log x - 1/(2x) - 1/(12x^2) + 1/(120x^4) - 1/(252x^6) + 1/(240x^8) - 1/(132x^10).
  const double s = f * (1.0 / 12 - f * (1.0 / 120 - f * (1.0 / 252 - f * (1.0 / 240 - f / 132))));
  return r + std::log(x) - 0.5 / x - s;
}

double incompleteBeta(double x, double a, double b) {
  if (x <= 0) return 0.0;
  if (x >= 1) return 1.0;
  const double ln_front = std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  const double front = std::exp(ln_front);
  if (x < (a + 1.0) / (a + b + 2.0)) return front * betaContinuedFraction(x, a, b) / a;
  return 1.0 - front * betaContinuedFraction(1.0 - x, b, a) / b;
}

double StudentT::logPdf(double x) const {
  const double s = x / sigma;
  return std::lgamma(0.5 * (nu + 1)) - std::lgamma(0.5 * nu) - 0.5 * std::log(nu * kPi) - std::log(sigma) -
         0.5 * (nu + 1) * std::log1p(s * s / nu);
}

double StudentT::pdf(double x) const { return std::exp(logPdf(x)); }

double StudentT::cdf(double x) const {
  const double t = x / sigma;
  // P(|T| > |t|) = I_{nu / (nu + t^2)}(nu / 2, 1 / 2).
  const double tail = 0.5 * incompleteBeta(nu / (nu + t * t), 0.5 * nu, 0.5);
  return t > 0 ? 1.0 - tail : tail;
}

double StudentT::quantile(double p) const {
  if (!(p > 0 && p < 1)) return p >= 1 ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
  if (p == 0.5) return 0.0;
  const bool upper = p > 0.5;
  const double q = upper ? 1.0 - p : p;  // the lower tail's probability, < 0.5
  // Standardised: find t > 0 with 0.5 I_{nu/(nu+t^2)}(nu/2, 1/2) = q, by bisection on log t.
  const StudentT unit{nu, 1.0};
  double hi = 1.0;
  while (1.0 - unit.cdf(hi) > q && hi < 1e12) hi *= 4.0;
  double lo = hi / 4.0;
  while (1.0 - unit.cdf(lo) < q && lo > 1e-12) lo /= 4.0;
  for (int i = 0; i < 100; ++i) {
    const double m = std::sqrt(lo * hi);
    if (1.0 - unit.cdf(m) > q) lo = m; else hi = m;
    if (hi - lo < 1e-13 * hi) break;
  }
  const double t = std::sqrt(lo * hi) * sigma;
  return upper ? t : -t;
}

double StudentT::energy(double x) const {
  const double s = x / sigma;
  return sigma * sigma * (nu + 1.0) * std::log1p(s * s / nu);
}

void evenSubsample(std::vector<float>& v, size_t max_n) {
  if (max_n == 0 || v.size() <= max_n) return;
  const size_t step = (v.size() + max_n - 1) / max_n;
  size_t k = 0;
  for (size_t i = 0; i < v.size(); i += step) v[k++] = v[i];
  v.resize(k);
}

StudentTFit fitStudentT(const std::vector<float>& x, const StudentTFitOptions& o, const StudentT& start) {
  StudentTFit fit;
  fit.dist = start;
  const size_t n = x.size();
  if (n < 10) return fit;
  std::vector<double> ax(n);
  for (size_t i = 0; i < n; ++i) ax[i] = std::abs(static_cast<double>(x[i]));
  std::vector<double> tmp = ax;
  std::nth_element(tmp.begin(), tmp.begin() + static_cast<long>(n / 2), tmp.end());
  const double mad = tmp[n / 2];
  StudentT d = start;
  if (mad > 0) d.sigma = 1.4826 * mad;
  if (!(d.sigma > 0) || !std::isfinite(d.sigma)) return fit;
  d.nu = std::clamp(d.nu, o.nu_min, o.nu_max);
  const bool mixture = o.outlier_range > 0;
  const double u_density = mixture ? 1.0 / (2.0 * o.outlier_range) : 0.0;
  double share = mixture ? o.initial_inlier_share : 1.0;
  std::vector<double> x2(n);
  for (size_t i = 0; i < n; ++i) x2[i] = ax[i] * ax[i];
  // For the nu step the samples are binned by q = x^2 / sigma^2 (log-spaced, 0.05 decades; each
  // bin holds its responsibility-weighted count and mean q), so the likelihood in nu costs about a
  // hundred terms per evaluation, not n.
  constexpr int kBins = 480;
  constexpr double kLogQMin = -12 * 2.302585092994046, kBinWidth = 0.05 * 2.302585092994046;  // q from 1e-12
  std::vector<double> bin_g(kBins), bin_gq(kBins), g;
  std::vector<int> used_bins;
  for (int it = 0; it < o.max_iterations; ++it) {
    // E-step: the t part's responsibility g and the latent precision weight w of each sample.
    const double ln_norm = std::lgamma(0.5 * (d.nu + 1)) - std::lgamma(0.5 * d.nu) - 0.5 * std::log(d.nu * kPi) - std::log(d.sigma);
    const double s2 = d.sigma * d.sigma;
    double sum_g = 0, sum_gw = 0, sum_gwx2 = 0;
    g.assign(n, 1.0);
    for (size_t i = 0; i < n; ++i) {
      const double q = x2[i] / s2;
      if (mixture) {
        const double ft = share * std::exp(ln_norm - 0.5 * (d.nu + 1) * std::log1p(q / d.nu));
        const double fu = (1.0 - share) * (ax[i] <= o.outlier_range ? u_density : 0.0);
        g[i] = ft + fu > 0 ? ft / (ft + fu) : 0.0;
      }
      const double w = (d.nu + 1) / (d.nu + q);
      sum_g += g[i];
      sum_gw += g[i] * w;
      sum_gwx2 += g[i] * w * x2[i];
    }
    if (!(sum_g > 1.0) || !(sum_gw > 0)) return fit;  // (almost) everything called an outlier: no fit
    StudentT nd = d;
    // Scale: the parameter-expanded EM step (Liu, Rubin and Wu 1998: divided by the sum of the
    // weights, not of the responsibilities), which converges much faster than plain EM's.
    nd.sigma = std::sqrt(sum_gwx2 / sum_gw);
    if (!(nd.sigma > 0) || !std::isfinite(nd.sigma)) return fit;
    if (mixture) share = std::clamp(sum_g / static_cast<double>(n), 1e-3, 1.0 - 1e-6);
    // nu: maximises the likelihood at the new scale (ECME), by golden section on log nu.
    const double ns2 = nd.sigma * nd.sigma;
    for (int b : used_bins) bin_g[static_cast<size_t>(b)] = bin_gq[static_cast<size_t>(b)] = 0;
    used_bins.clear();
    for (size_t i = 0; i < n; ++i) {
      if (g[i] <= 0) continue;
      const double q = x2[i] / ns2;
      if (!(q > 0)) continue;  // a sample at exactly 0 adds log(1 + 0) = 0
      const int b = std::clamp(static_cast<int>((std::log(q) - kLogQMin) / kBinWidth), 0, kBins - 1);
      if (bin_g[static_cast<size_t>(b)] == 0) used_bins.push_back(b);
      bin_g[static_cast<size_t>(b)] += g[i];
      bin_gq[static_cast<size_t>(b)] += g[i] * q;
    }
    const double total_g = sum_g;
    auto loglik = [&](double nu) {
      double s = 0;
      for (int b : used_bins) {
        const double gb = bin_g[static_cast<size_t>(b)];
        s += gb * std::log1p(bin_gq[static_cast<size_t>(b)] / gb / nu);
      }
      return total_g * (std::lgamma(0.5 * (nu + 1)) - std::lgamma(0.5 * nu) - 0.5 * std::log(nu)) - 0.5 * (nu + 1) * s;
    };
    {
      // Within a factor of 4 of the current nu (a step of the iteration rarely goes further; the
      // next one continues), to a tenth of the tolerance.
      constexpr double phi = 0.6180339887498949;
      const double ln = std::log(d.nu);
      double a = std::max(std::log(o.nu_min), ln - 1.4), bnd = std::min(std::log(o.nu_max), ln + 1.4);
      double c1 = bnd - phi * (bnd - a), c2 = a + phi * (bnd - a);
      double f1 = loglik(std::exp(c1)), f2 = loglik(std::exp(c2));
      const double log_tol = std::max(0.1 * o.tolerance, 1e-7);
      for (int k = 0; k < 60 && bnd - a > log_tol; ++k) {
        if (f1 > f2) { bnd = c2; c2 = c1; f2 = f1; c1 = bnd - phi * (bnd - a); f1 = loglik(std::exp(c1)); }
        else { a = c1; c1 = c2; f1 = f2; c2 = a + phi * (bnd - a); f2 = loglik(std::exp(c2)); }
      }
      nd.nu = std::exp(0.5 * (a + bnd));
    }
    const bool small = std::abs(nd.sigma - d.sigma) <= o.tolerance * d.sigma && std::abs(nd.nu - d.nu) <= o.tolerance * d.nu;
    d = nd;
    fit.iterations = it + 1;
    if (small) {
      fit.converged = true;
      break;
    }
  }
  fit.dist = d;
  fit.inlier_share = share;
  fit.ok = true;
  return fit;
}

}  // namespace dsmloop
