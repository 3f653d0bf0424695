#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/error.h"
#include "place_test_util.h"

namespace dsmloop {
namespace {

// A vocabulary trained on ORB features of random scenes, and the BoW vectors of 12 other scenes.
struct SceneFixture : ::testing::Test {
  static void SetUpTestSuite() {
    std::vector<std::vector<OrbDescriptor>> train;
    OrbFeatureOptions orb;
    orb.num_features = 600;
    for (uint64_t s = 100; s < 116; ++s) {
      std::vector<OrbDescriptor> d;
      for (const Corner& c : extractOrbFeatures(test::randomScene(s), orb)) d.push_back(c.descriptor);
      train.push_back(d);
    }
    VocabularyOptions vo;
    vo.k = 8;
    vo.L = 3;
    voc = new Vocabulary(Vocabulary::train(train, vo));
    for (uint64_t s = 0; s < 12; ++s) scenes.push_back(test::randomScene(s));
  }
  static void TearDownTestSuite() {
    delete voc;
    scenes.clear();
  }
  static BowVector bowOf(const cv::Mat& img) {
    OrbFeatureOptions orb;
    orb.num_features = 600;
    std::vector<OrbDescriptor> d;
    for (const Corner& c : extractOrbFeatures(img, orb)) d.push_back(c.descriptor);
    return voc->transform(d);
  }
  static Vocabulary* voc;
  static std::vector<cv::Mat> scenes;
};
Vocabulary* SceneFixture::voc = nullptr;
std::vector<cv::Mat> SceneFixture::scenes;

TEST_F(SceneFixture, NearDuplicateComesFirst) {
  KeyframeDatabase db;
  for (size_t i = 0; i < scenes.size(); ++i) db.add(static_cast<KeyframeId>(10 * i), bowOf(scenes[i]));
  EXPECT_EQ(db.size(), scenes.size());
  for (size_t q : {2u, 7u, 11u}) {
    const BowVector bow = bowOf(test::perturb(scenes[q], 4.5, -3.0, 3.0, q));
    PlaceQueryOptions opt;
    opt.top_n = 3;
    const auto cands = db.query(bow, opt);
    ASSERT_EQ(cands.size(), 3u);
    EXPECT_EQ(cands[0].id, static_cast<KeyframeId>(10 * q));
    EXPECT_GT(cands[0].score, 1.1 * cands[1].score);
    EXPECT_GE(cands[1].score, cands[2].score);
    EXPECT_NEAR(cands[0].score, Vocabulary::score(bow, db.bow(10 * q)), 1e-5);
    // Excluding it hands the first place to another keyframe.
    const auto ex = db.query(bow, opt, 0.0, std::unordered_set<KeyframeId>{static_cast<KeyframeId>(10 * q)});
    ASSERT_FALSE(ex.empty());
    EXPECT_NE(ex[0].id, static_cast<KeyframeId>(10 * q));
    EXPECT_EQ(ex[0].id, cands[1].id);
    // A predicate excluding everything leaves nothing.
    EXPECT_TRUE(db.query(bow, opt, 0.0, [](KeyframeId) { return true; }).empty());
  }
}

TEST(KeyframeDatabase, NormalisationThresholdsAndRemoval) {
  KeyframeDatabase db;
  db.add(1, {{0, 0.5f}, {1, 0.5f}});
  db.add(2, {{1, 0.5f}, {2, 0.5f}});
  db.add(3, {{5, 1.0f}});
  EXPECT_THROW(db.add(2, {{0, 1.f}}), std::invalid_argument);
  EXPECT_THROW(db.add(-1, {{0, 1.f}}), std::invalid_argument);
  const BowVector q{{0, 0.25f}, {1, 0.25f}, {2, 0.5f}};
  PlaceQueryOptions opt;
  opt.top_n = 10;
  auto c = db.query(q, opt);
  ASSERT_EQ(c.size(), 2u);  // keyframe 3 shares no word
  EXPECT_EQ(c[0].id, 2);    // min(.25,.5) + min(.5,.5) = .75
  EXPECT_NEAR(c[0].score, 0.75, 1e-6);
  EXPECT_EQ(c[0].shared_words, 2);
  EXPECT_EQ(c[1].id, 1);
  EXPECT_NEAR(c[1].score, 0.5, 1e-6);
  EXPECT_NEAR(c[0].normalised, 0.75, 1e-6);
  // Normalised against the score with the previous keyframe (0.6): 1.25 and 0.833.
  opt.min_normalised = 1.0;
  c = db.query(q, opt, 0.6);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_NEAR(c[0].normalised, 0.75 / 0.6, 1e-6);
  opt.min_normalised = 0;
  opt.min_score = 0.6;
  EXPECT_EQ(db.query(q, opt).size(), 1u);
  opt.min_score = 0;
  opt.top_n = 1;
  EXPECT_EQ(db.query(q, opt).size(), 1u);
  EXPECT_NEAR(db.score(1, 2), 0.5, 1e-6);
  db.remove(2);
  EXPECT_FALSE(db.contains(2));
  EXPECT_EQ(db.size(), 2u);
  opt.top_n = 10;
  c = db.query(q, opt);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].id, 1);
  db.remove(2);  // no-op
  db.add(2, {{2, 1.f}});  // an id can come back after removal
  EXPECT_EQ(db.query(q, opt).size(), 2u);
  opt.top_n = 0;
  EXPECT_THROW(db.query(q, opt), InputError);
}

TEST(KeyframeDatabase, ConcurrentWriterAndReader) {
  KeyframeDatabase db;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (int i = 0; i < 2000; ++i) db.add(i, {{static_cast<WordId>(i % 50), 0.5f}, {static_cast<WordId>(50 + i % 7), 0.5f}});
    done = true;
  });
  size_t queries = 0;
  PlaceQueryOptions opt;
  while (!done || queries < 10) {
    const auto c = db.query({{3, 1.f}}, opt);
    for (const auto& x : c) EXPECT_EQ(x.id % 50, 3);
    ++queries;
  }
  writer.join();
  EXPECT_EQ(db.size(), 2000u);
  EXPECT_EQ(db.query({{3, 1.f}}, opt).size(), 5u);
}

}  // namespace
}  // namespace dsmloop
