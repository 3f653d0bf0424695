#pragma once
// Descriptor matching between two keyframes through their direct indices (feature vectors): only
// descriptors under the same vocabulary node are compared (as DBoW2/ORB-SLAM's SearchByBoW).
#include <cstdint>
#include <vector>

#include "dsmloop/place/corners.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct OrbMatchOptions {
  int max_distance = 50;   ///< maximum Hamming distance of a match
  double ratio = 0.8;      ///< best / second best distance must be below this (1: no ratio test)

  template <class V>
  void visit(V& v) { v("max_distance", max_distance); v("ratio", ratio); }
  void check() const;
};

struct DescriptorMatch {
  uint32_t a = 0, b = 0;  ///< indices into the two descriptor lists
  int distance = 0;
};

/// Matches descriptors `da` (indexed by feature vector `fa`) against `db` (`fb`), comparing only
/// within shared nodes. Every descriptor of b is matched at most once (the closest a wins; ties:
/// smaller a index). Sorted by a. Deterministic.
std::vector<DescriptorMatch> matchByFeatureVector(const FeatureVector& fa,
                                                  const std::vector<OrbDescriptor>& da,
                                                  const FeatureVector& fb,
                                                  const std::vector<OrbDescriptor>& db,
                                                  const OrbMatchOptions& options = {});

/// Brute-force matching (all pairs) with the same rules, for checks and small sets.
std::vector<DescriptorMatch> matchBruteForce(const std::vector<OrbDescriptor>& da,
                                             const std::vector<OrbDescriptor>& db,
                                             const OrbMatchOptions& options = {});

}  // namespace dsmloop
