#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <unistd.h>

#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/error.h"
#include "place_test_util.h"

namespace dsmloop {
namespace {

std::string tempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("dsmloop_place_" + std::to_string(::getpid()) + "_" + name)).string();
}

std::vector<char> readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}
void writeAll(const std::string& p, const std::vector<char>& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(b.data(), static_cast<std::streamsize>(b.size()));
}

std::string loadError(const std::string& p) {
  try {
    Vocabulary::load(p);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

VocabularyOptions smallOptions(uint64_t seed = 7) {
  VocabularyOptions o;
  o.k = 6;
  o.L = 3;
  o.seed = seed;
  return o;
}

TEST(Vocabulary, TrainingIsDeterministicAndWellFormed) {
  const auto images = test::clusteredDescriptors(1, 120, 30, 200, 12);
  const Vocabulary a = Vocabulary::train(images, smallOptions());
  const Vocabulary b = Vocabulary::train(images, smallOptions());
  ASSERT_EQ(a.numNodes(), b.numNodes());
  for (size_t i = 0; i < a.numNodes(); ++i) {
    EXPECT_EQ(a.nodes()[i].descriptor, b.nodes()[i].descriptor);
    EXPECT_EQ(a.nodes()[i].parent, b.nodes()[i].parent);
  }
  for (WordId w = 0; w < a.numWords(); ++w) EXPECT_EQ(a.wordWeight(w), b.wordWeight(w));

  EXPECT_EQ(a.k(), 6);
  EXPECT_EQ(a.L(), 3);
  EXPECT_LE(a.numWords(), 216u);
  EXPECT_GT(a.numWords(), 100u);  // 120 clusters over 216 possible leaves: most get split apart
  for (const auto& n : a.nodes()) {
    EXPECT_LE(n.depth, 3);
    EXPECT_LE(n.children, 6u);
    EXPECT_NE(n.children, 1u);
    EXPECT_EQ(n.children == 0, n.word >= 0);
  }
  // A different seed gives a different (but equally valid) tree.
  const Vocabulary c = Vocabulary::train(images, smallOptions(8));
  bool differs = c.numNodes() != a.numNodes();
  for (size_t i = 0; !differs && i < a.numNodes(); ++i)
    differs = a.nodes()[i].descriptor != c.nodes()[i].descriptor;
  EXPECT_TRUE(differs);
}

TEST(Vocabulary, TransformAndScore) {
  const auto images = test::clusteredDescriptors(2, 60, 20, 150, 10);
  const Vocabulary voc = Vocabulary::train(images, smallOptions());
  BowVector v0, v1, v0again;
  FeatureVector f0;
  voc.transform(images[0], v0, &f0, 2);
  voc.transform(images[1], v1);
  voc.transform(images[0], v0again);
  ASSERT_FALSE(v0.empty());
  double sum = 0;
  for (size_t i = 0; i < v0.size(); ++i) {
    sum += v0[i].second;
    EXPECT_GT(v0[i].second, 0.f);
    if (i) { EXPECT_LT(v0[i - 1].first, v0[i].first); }
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_EQ(v0, v0again);
  EXPECT_NEAR(Vocabulary::score(v0, v0), 1.0, 1e-5);
  const double s01 = Vocabulary::score(v0, v1);
  EXPECT_NEAR(s01, Vocabulary::score(v1, v0), 1e-12);
  EXPECT_GT(s01, 0.0);
  EXPECT_LT(s01, 0.9);
  // The score equals 1 - 0.5 |v0 - v1|_1 computed densely.
  std::vector<double> d0(voc.numWords(), 0), d1(voc.numWords(), 0);
  for (auto& [w, x] : v0) d0[w] = x;
  for (auto& [w, x] : v1) d1[w] = x;
  double l1 = 0;
  for (size_t w = 0; w < d0.size(); ++w) l1 += std::abs(d0[w] - d1[w]);
  EXPECT_NEAR(s01, 1.0 - 0.5 * l1, 1e-5);
  EXPECT_EQ(Vocabulary::score(v0, {}), 0.0);

  // The word of each descriptor lies below its feature-vector node at depth 2.
  size_t total = 0;
  for (const auto& [node, idx] : f0) {
    EXPECT_EQ(voc.nodes()[node].depth, 2);
    for (uint32_t i : idx) {
      NodeId n = voc.wordNode(voc.transform(images[0][i]));
      while (voc.nodes()[n].depth > 2) n = voc.nodes()[n].parent;
      EXPECT_EQ(n, node);
    }
    total += idx.size();
  }
  EXPECT_EQ(total, images[0].size());
  // The word is the result of a greedy descent: no sibling of the chosen leaf is closer.
  for (const OrbDescriptor& d : images[3]) {
    const NodeId leaf = voc.wordNode(voc.transform(d));
    const auto& parent = voc.nodes()[voc.nodes()[leaf].parent];
    for (uint32_t c = parent.first_child; c < parent.first_child + parent.children; ++c)
      EXPECT_LE(hammingDistance(d, voc.nodes()[leaf].descriptor), hammingDistance(d, voc.nodes()[c].descriptor));
  }
}

TEST(Vocabulary, IdfFavoursRareWords) {
  // Word A in every image, word B in one image only.
  std::vector<std::vector<OrbDescriptor>> images(10);
  OrbDescriptor a{}, b{~0ull, ~0ull, ~0ull, ~0ull}, c{~0ull, 0, ~0ull, 0};
  for (auto& im : images) { im.push_back(a); im.push_back(c); }
  images[4].push_back(b);
  VocabularyOptions o;
  o.k = 3;
  o.L = 2;
  const Vocabulary voc = Vocabulary::train(images, o);
  EXPECT_EQ(voc.numWords(), 3u);
  EXPECT_EQ(voc.wordWeight(voc.transform(a)), 0.f);  // log(10 / 10)
  EXPECT_NEAR(voc.wordWeight(voc.transform(b)), std::log(10.0), 1e-6);
  EXPECT_THROW(Vocabulary::train({{}, {}}, o), InputError);
}

TEST(Vocabulary, SaveLoadRoundTripAndCorruption) {
  const auto images = test::clusteredDescriptors(3, 80, 20, 150, 10);
  Vocabulary voc = Vocabulary::train(images, smallOptions());
  voc.setProvenance("dsmloop vocab train test");
  const std::string p = tempPath("voc.dsmvoc");
  voc.save(p);
  const Vocabulary back = Vocabulary::load(p);
  EXPECT_EQ(back.k(), voc.k());
  EXPECT_EQ(back.L(), voc.L());
  EXPECT_EQ(back.numWords(), voc.numWords());
  EXPECT_EQ(back.numNodes(), voc.numNodes());
  EXPECT_EQ(back.provenance(), "dsmloop vocab train test");
  for (const auto& im : images) {
    BowVector x, y;
    FeatureVector fx, fy;
    voc.transform(im, x, &fx, 2);
    back.transform(im, y, &fy, 2);
    EXPECT_EQ(x, y);
    EXPECT_EQ(fx, fy);
  }
  const std::vector<char> good = readAll(p);
  // Saving again gives the same bytes.
  back.save(p + ".2");
  EXPECT_EQ(readAll(p + ".2"), good);

  auto bad = good;
  bad[good.size() / 2] ^= 0x10;
  writeAll(p + ".flip", bad);
  EXPECT_NE(loadError(p + ".flip").find("checksum"), std::string::npos) << loadError(p + ".flip");

  writeAll(p + ".trunc", std::vector<char>(good.begin(), good.begin() + static_cast<long>(good.size()) - 100));
  EXPECT_NE(loadError(p + ".trunc").find("truncated"), std::string::npos);
  writeAll(p + ".short", std::vector<char>(good.begin(), good.begin() + 12));
  EXPECT_NE(loadError(p + ".short").find("truncated"), std::string::npos);

  bad = good;
  bad[8] = 2;  // version 2
  writeAll(p + ".ver", bad);
  EXPECT_NE(loadError(p + ".ver").find("version 2"), std::string::npos) << loadError(p + ".ver");

  bad = good;
  bad[0] = 'X';
  writeAll(p + ".magic", bad);
  EXPECT_NE(loadError(p + ".magic").find("magic"), std::string::npos);

  bad = good;
  bad.push_back(0);
  writeAll(p + ".long", bad);
  EXPECT_NE(loadError(p + ".long").find("trailing"), std::string::npos);

  EXPECT_NE(loadError(p + ".missing").find("cannot open"), std::string::npos);
  const std::string err = loadError(p + ".flip");
  EXPECT_EQ(err.rfind(p + ".flip", 0), 0u) << "message must name the file: " << err;
  for (const char* s : {"", ".2", ".flip", ".trunc", ".short", ".ver", ".magic", ".long"})
    std::remove((p + s).c_str());
}

// Files with a valid checksum but a malformed tree are refused too (never a crash or a bad tree).
TEST(Vocabulary, MalformedTreeWithValidChecksumRefused) {
  const auto images = test::clusteredDescriptors(4, 40, 10, 100, 10);
  Vocabulary voc = Vocabulary::train(images, smallOptions());
  voc.setProvenance("x");
  const std::string p = tempPath("malformed.dsmvoc");
  voc.save(p);
  const std::vector<char> good = readAll(p);
  const size_t nodes_at = 8 + 6 * 4 + 1;  // header + provenance "x"
  auto withChecksum = [&](std::vector<char> b) {
    const uint64_t h = fnv1a64(b.data(), b.size() - 8);
    std::memcpy(b.data() + b.size() - 8, &h, 8);
    writeAll(p, b);
    return loadError(p);
  };
  auto setU32 = [](std::vector<char>& b, size_t at, uint32_t v) { std::memcpy(b.data() + at, &v, 4); };
  ASSERT_EQ(withChecksum(good), "");
  auto b = good;
  setU32(b, nodes_at, 5);  // node 1 claims parent 5
  EXPECT_NE(withChecksum(b).find("parent"), std::string::npos) << withChecksum(b);
  b = good;
  setU32(b, 24, static_cast<uint32_t>(voc.numWords() + 1));  // word count
  EXPECT_NE(withChecksum(b).find("words"), std::string::npos);
  b = good;
  const float nan = std::nanf("");
  std::memcpy(b.data() + nodes_at + 36, &nan, 4);  // weight of node 1
  EXPECT_NE(withChecksum(b).find("weight"), std::string::npos);
  // Found by fuzzing (fuzz/corpus/vocab/regression-subnormal-weight, regression-huge-weight): a
  // subnormal weight passed, and the BoW normalisation 1 / sum overflowed to an infinite weight; a
  // huge one (1.7e38) made the sum itself infinite and the BoW weights NaN. An IDF of at most 2^32
  // images is 0 or in [2.3e-10, 22.2].
  for (const float w : {1e-44f, 1e-20f, -1.0f, 1.7e38f, 30.f, std::numeric_limits<float>::infinity()}) {
    b = good;
    std::memcpy(b.data() + nodes_at + 36, &w, 4);
    EXPECT_NE(withChecksum(b).find("weight"), std::string::npos) << w;
  }
  b = good;
  setU32(b, 16, 1);  // L = 1 but the tree is deeper
  EXPECT_NE(withChecksum(b).find("deeper"), std::string::npos);
  b = good;
  setU32(b, 20, 0xffffffffu);  // absurd node count: truncated, no huge allocation
  EXPECT_NE(withChecksum(b).find("truncated"), std::string::npos);
  b = good;
  setU32(b, 28, 0x7fffffffu);  // absurd provenance length
  EXPECT_NE(withChecksum(b).find("truncated"), std::string::npos);
  // The last node moved under the root after its siblings' parents: breadth-first order broken.
  b = good;
  setU32(b, nodes_at + (voc.numNodes() - 2) * 40, 0);
  EXPECT_NE(withChecksum(b).find("breadth-first"), std::string::npos) << withChecksum(b);
  std::remove(p.c_str());
}

TEST(Vocabulary, OptionsChecked) {
  VocabularyOptions o;
  o.k = 1;
  EXPECT_THROW(o.check(), InputError);
  o = {};
  o.L = 0;
  EXPECT_THROW(o.check(), InputError);
  o = {};
  o.k = 64;
  o.L = 8;
  EXPECT_THROW(o.check(), InputError);
  EXPECT_NO_THROW(VocabularyOptions{}.check());
}

TEST(Vocabulary, DefaultVocabularyIsFoundAndLoads) {
  const std::string p = findDefaultVocabulary(DSMLOOP_SOURCE_DIR);
  if (p.empty()) GTEST_SKIP() << "no data/vocab/default.dsmvoc in the source tree";
  const Vocabulary voc = Vocabulary::load(p);
  EXPECT_GT(voc.numWords(), 1000u);
  EXPECT_NE(voc.provenance().find("vocab train"), std::string::npos);
  EXPECT_EQ(defaultVocabularyPath(DSMLOOP_SOURCE_DIR), p);
  // Found next to the executable too when the build tree is <source>/build.
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec && std::filesystem::equivalent(exe.parent_path() / ".." / "..", DSMLOOP_SOURCE_DIR, ec)) {
    EXPECT_EQ(findDefaultVocabulary(), p);
  }
}

}  // namespace
}  // namespace dsmloop
