#pragma once
// A hierarchical bag-of-words vocabulary over 256-bit binary (ORB) descriptors.
//
// Training: hierarchical k-majority clustering (Hamming k-medians with k-means++ seeding and a
// seeded RNG), branching factor k, depth L. The leaves are the words. Word weights are TF-IDF with
// IDF = log(N / n_w) from the training images (N images, n_w of them contain word w).
// BoW vectors are L1-normalised; score(a, b) = 1 - 0.5 * |a - b|_1 (DBoW2's L1 score), in [0, 1].
// The feature vector (direct index) groups a frame's descriptors by their tree node at a chosen
// depth (1 = children of the root ... L = words) so that matching only compares features sharing
// a node.
//
// File format (little endian), see docs/place.md: magic "DSMLPVOC", u32 version, u32 k, u32 L,
// u32 nodes, u32 words, u32 provenance length, provenance (UTF-8), per node except the root
// {u32 parent, 32 B descriptor, f32 weight}, then u64 FNV-1a of everything before it.
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "dsmloop/place/corners.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

using WordId = uint32_t;
using NodeId = uint32_t;

/// Sparse BoW vector: (word id, weight), sorted by word id, weights sum to 1 (unless empty).
using BowVector = std::vector<std::pair<WordId, float>>;
/// Direct index: (node id at the chosen depth, indices of the descriptors under it), sorted by node.
using FeatureVector = std::vector<std::pair<NodeId, std::vector<uint32_t>>>;

struct VocabularyOptions {
  int k = 10;                   ///< branching factor
  int L = 4;                    ///< depth (levels below the root)
  uint64_t seed = 1;            ///< RNG seed of the k-means++ seeding
  int max_iterations = 10;      ///< k-medians iterations per node (stops early at convergence)

  template <class V>
  void visit(V& v) {
    v("k", k); v("L", L); v("seed", seed); v("max_iterations", max_iterations);
  }
  void check() const;
};

class Vocabulary {
 public:
  struct Node {
    OrbDescriptor descriptor{};
    uint32_t parent = 0;
    uint32_t first_child = 0;  ///< children are contiguous: [first_child, first_child + children)
    uint32_t children = 0;
    int32_t word = -1;         ///< word id of a leaf, -1 for inner nodes
    uint8_t depth = 0;         ///< root 0
  };

  Vocabulary() = default;

  /// Trains on the descriptors of a set of training images (one vector per image).
  /// `progress(done, total)` is called with the number of descriptors placed in final nodes.
  /// Throws InputError when there are no descriptors. Deterministic for a given seed.
  static Vocabulary train(const std::vector<std::vector<OrbDescriptor>>& images,
                          const VocabularyOptions& options,
                          const std::function<void(size_t, size_t)>& progress = {});

  /// Reads a vocabulary file; throws InputError naming the file for a missing, truncated, corrupt
  /// (checksum) or wrong-version file.
  static Vocabulary load(const std::string& path);
  /// The same for the bytes of a vocabulary file; `source` names them in error messages.
  static Vocabulary fromBytes(const std::vector<char>& bytes, const std::string& source);
  /// Writes the vocabulary; throws InputError on I/O failure.
  void save(const std::string& path) const;

  bool empty() const { return words_.empty(); }
  int k() const { return k_; }
  int L() const { return L_; }
  size_t numWords() const { return words_.size(); }
  size_t numNodes() const { return nodes_.size(); }
  const std::vector<Node>& nodes() const { return nodes_; }
  float wordWeight(WordId w) const { return weights_[w]; }
  NodeId wordNode(WordId w) const { return words_[w]; }
  /// Free text stored with the file: how it was trained (command line, inputs, counts).
  const std::string& provenance() const { return provenance_; }
  void setProvenance(std::string p) { provenance_ = std::move(p); }

  /// The word of one descriptor.
  WordId transform(const OrbDescriptor& d) const;
  /// The BoW vector of a set of descriptors and, when `features` is not null, the direct index at
  /// depth `feature_depth` (1..L; clamped). Throws std::logic_error on an empty vocabulary.
  void transform(const std::vector<OrbDescriptor>& descriptors, BowVector& bow,
                 FeatureVector* features = nullptr, int feature_depth = 2) const;
  BowVector transform(const std::vector<OrbDescriptor>& descriptors) const {
    BowVector v;
    transform(descriptors, v);
    return v;
  }

  /// L1 score of two L1-normalised BoW vectors: 1 - 0.5 |a - b|_1, in [0, 1].
  static double score(const BowVector& a, const BowVector& b);

 private:
  int k_ = 0, L_ = 0;
  std::vector<Node> nodes_;     ///< breadth-first; node 0 is the root
  std::vector<NodeId> words_;   ///< word id -> node
  std::vector<float> weights_;  ///< word id -> IDF weight
  std::string provenance_;

  void finalizeStructure();     ///< children ranges, depths and word ids from the parents
};

/// FNV-1a 64-bit hash (the vocabulary file checksum).
uint64_t fnv1a64(const void* data, size_t size, uint64_t h = 0xcbf29ce484222325ull);

/// Finds the shipped default vocabulary (data/vocab/default.dsmvoc): next to the executable's
/// source tree (<exe>/../../data/vocab, <exe>/../data/vocab), in an install tree
/// (<exe>/../share/dsmloop/vocab, /usr/local/share/dsmloop/vocab, /usr/share/dsmloop/vocab), or
/// under `source_dir`/data/vocab when given. Returns "" when none exists.
std::string findDefaultVocabulary(const std::string& source_dir = "");
/// Like findDefaultVocabulary() but throws InputError listing where it looked.
std::string defaultVocabularyPath(const std::string& source_dir = "");

}  // namespace dsmloop
