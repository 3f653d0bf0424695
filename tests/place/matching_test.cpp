#include <gtest/gtest.h>

#include <set>

#include "dsmloop/place/matching.h"
#include "dsmloop/util/error.h"
#include "place_test_util.h"

namespace dsmloop {
namespace {

TEST(Matching, FeatureVectorMatchesAreGeometricallyRight) {
  OrbFeatureOptions orb;
  orb.num_features = 800;
  std::vector<std::vector<OrbDescriptor>> train;
  for (uint64_t s = 200; s < 210; ++s) {
    std::vector<OrbDescriptor> d;
    for (const Corner& c : extractOrbFeatures(test::randomScene(s), orb)) d.push_back(c.descriptor);
    train.push_back(d);
  }
  VocabularyOptions vo;
  vo.k = 8;
  vo.L = 3;
  const Vocabulary voc = Vocabulary::train(train, vo);

  const cv::Mat img = test::randomScene(1);
  const cv::Mat moved = test::perturb(img, 6.0, -4.0, 2.0, 3);
  const auto fa = extractOrbFeatures(img, orb), fb = extractOrbFeatures(moved, orb);
  std::vector<OrbDescriptor> da, db;
  for (const auto& c : fa) da.push_back(c.descriptor);
  for (const auto& c : fb) db.push_back(c.descriptor);
  BowVector ba, bb;
  FeatureVector va, vb;
  voc.transform(da, ba, &va, 2);
  voc.transform(db, bb, &vb, 2);
  OrbMatchOptions mo;
  const auto m = matchByFeatureVector(va, da, vb, db, mo);
  ASSERT_GT(m.size(), 100u);
  std::set<uint32_t> used_b;
  size_t right = 0;
  for (size_t i = 0; i < m.size(); ++i) {
    EXPECT_LE(m[i].distance, mo.max_distance);
    EXPECT_EQ(m[i].distance, hammingDistance(da[m[i].a], db[m[i].b]));
    EXPECT_TRUE(used_b.insert(m[i].b).second) << "b matched twice";
    if (i) { EXPECT_LT(m[i - 1].a, m[i].a); }
    right += cv::norm(fa[m[i].a].px + cv::Point2f(6, -4) - fb[m[i].b].px) < 3.0;
  }
  EXPECT_GT(right, m.size() * 9 / 10);
  // Brute force finds at least as many right matches; the direct index loses only a few.
  const auto bf = matchBruteForce(da, db, mo);
  size_t bf_right = 0;
  for (const auto& x : bf) bf_right += cv::norm(fa[x.a].px + cv::Point2f(6, -4) - fb[x.b].px) < 3.0;
  EXPECT_GE(bf_right + 20, right);
  EXPECT_GT(right, bf_right / 2);
  // Unrelated images give few matches.
  const auto fc = extractOrbFeatures(test::randomScene(99), orb);
  std::vector<OrbDescriptor> dc;
  for (const auto& c : fc) dc.push_back(c.descriptor);
  BowVector bc;
  FeatureVector vc;
  voc.transform(dc, bc, &vc, 2);
  EXPECT_LT(matchByFeatureVector(va, da, vc, dc, mo).size(), m.size() / 4);
}

TEST(Matching, RulesOnHandMadeDescriptors) {
  const OrbDescriptor z{}, one{1, 0, 0, 0}, three{7, 0, 0, 0}, far{~0ull, ~0ull, 0, 0};
  OrbMatchOptions o;
  o.ratio = 1.0;
  // a0 = z matches b0 = one (distance 1); a1 = one also prefers b0 (distance 0) and wins it.
  auto m = matchBruteForce({z, one}, {one, far}, o);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].a, 1u);
  EXPECT_EQ(m[0].b, 0u);
  EXPECT_EQ(m[0].distance, 0);
  // Ratio test: z is at 1 from `one` and 3 from `three`: 1 < 0.5 * 3 passes, 0.3 fails.
  o.ratio = 0.5;
  EXPECT_EQ(matchBruteForce({z}, {one, three}, o).size(), 1u);
  o.ratio = 0.3;
  EXPECT_TRUE(matchBruteForce({z}, {one, three}, o).empty());
  o.ratio = 1.0;
  o.max_distance = 0;
  EXPECT_TRUE(matchBruteForce({z}, {one}, o).empty());
  o.max_distance = -1;
  EXPECT_THROW(o.check(), InputError);
  // Feature vectors: only shared nodes are compared.
  o = {};
  o.ratio = 1.0;
  const FeatureVector fa{{3, {0}}}, fb{{4, {0}}};
  EXPECT_TRUE(matchByFeatureVector(fa, {z}, fb, {z}, o).empty());
  EXPECT_EQ(matchByFeatureVector(fa, {z}, {{3, {0}}}, {z}, o).size(), 1u);
}

}  // namespace
}  // namespace dsmloop
