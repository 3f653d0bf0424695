#include "dsmloop/place/matching.h"

#include <algorithm>
#include <climits>
#include <cmath>

namespace dsmloop {

void OrbMatchOptions::check() const {
  requireOption(max_distance >= 0 && max_distance <= 256, "orb_match.max_distance", "must be in [0, 256]");
  requireOption(std::isfinite(ratio) && ratio > 0 && ratio <= 1, "orb_match.ratio", "must be in (0, 1]");
}

namespace {

struct Best {
  int d1 = INT_MAX, d2 = INT_MAX;
  uint32_t b = 0;
};

void consider(Best& best, int d, uint32_t b) {
  if (d < best.d1) {
    best.d2 = best.d1;
    best.d1 = d;
    best.b = b;
  } else if (d < best.d2) {
    best.d2 = d;
  }
}

bool accept(const Best& best, const OrbMatchOptions& o) {
  if (best.d1 > o.max_distance) return false;
  if (o.ratio < 1 && best.d2 != INT_MAX && static_cast<double>(best.d1) >= o.ratio * best.d2) return false;
  return true;
}

/// Keeps, for every b, only the closest a (ties: smaller a), then sorts by a.
std::vector<DescriptorMatch> uniqueInB(std::vector<DescriptorMatch> m) {
  std::sort(m.begin(), m.end(), [](const DescriptorMatch& x, const DescriptorMatch& y) {
    return x.b != y.b ? x.b < y.b : (x.distance != y.distance ? x.distance < y.distance : x.a < y.a);
  });
  std::vector<DescriptorMatch> out;
  for (const auto& x : m)
    if (out.empty() || out.back().b != x.b) out.push_back(x);
  std::sort(out.begin(), out.end(), [](const DescriptorMatch& x, const DescriptorMatch& y) { return x.a < y.a; });
  return out;
}

}  // namespace

std::vector<DescriptorMatch> matchByFeatureVector(const FeatureVector& fa,
                                                  const std::vector<OrbDescriptor>& da,
                                                  const FeatureVector& fb,
                                                  const std::vector<OrbDescriptor>& db,
                                                  const OrbMatchOptions& options) {
  options.check();
  std::vector<DescriptorMatch> m;
  auto ia = fa.begin(), ib = fb.begin();
  while (ia != fa.end() && ib != fb.end()) {
    if (ia->first < ib->first) { ++ia; continue; }
    if (ib->first < ia->first) { ++ib; continue; }
    for (uint32_t a : ia->second) {
      if (a >= da.size()) continue;
      Best best;
      for (uint32_t b : ib->second)
        if (b < db.size()) consider(best, hammingDistance(da[a], db[b]), b);
      if (accept(best, options)) m.push_back({a, best.b, best.d1});
    }
    ++ia;
    ++ib;
  }
  return uniqueInB(std::move(m));
}

std::vector<DescriptorMatch> matchBruteForce(const std::vector<OrbDescriptor>& da,
                                             const std::vector<OrbDescriptor>& db,
                                             const OrbMatchOptions& options) {
  options.check();
  std::vector<DescriptorMatch> m;
  for (uint32_t a = 0; a < da.size(); ++a) {
    Best best;
    for (uint32_t b = 0; b < db.size(); ++b) consider(best, hammingDistance(da[a], db[b]), b);
    if (accept(best, options)) m.push_back({a, best.b, best.d1});
  }
  return uniqueInB(std::move(m));
}

}  // namespace dsmloop
