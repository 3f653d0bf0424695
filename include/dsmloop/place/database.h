#pragma once
// Keyframe database for loop candidates: an inverted index word -> (keyframe, weight) over the
// BoW vectors of the keyframes added so far.
//
// query() scores every keyframe sharing a word with the query by the L1 score (see
// Vocabulary::score), skips excluded keyframes (the active window, the covisible keyframes of the
// query), and normalises by a reference score, normally the score between the query keyframe and
// its previous keyframe (as ORB-SLAM and LDSO do), so that a threshold means "at least as similar
// as the neighbour". Thread-safe for concurrent add() and query() (one mutex).
#include <cstdint>
#include <functional>
#include <mutex>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

using KeyframeId = int64_t;

struct PlaceQueryOptions {
  int top_n = 5;              ///< at most this many candidates, best first
  double min_score = 0.0;     ///< minimum raw L1 score
  double min_normalised = 0.0;  ///< minimum score / reference score (used when reference > 0)

  template <class V>
  void visit(V& v) { v("top_n", top_n); v("min_score", min_score); v("min_normalised", min_normalised); }
  void check() const;
};

struct PlaceCandidate {
  KeyframeId id = -1;
  double score = 0;        ///< raw L1 score in [0, 1]
  double normalised = 0;   ///< score / reference score (= score when no reference is given)
  int shared_words = 0;    ///< number of words the two vectors share
};

class KeyframeDatabase {
 public:
  /// Adds a keyframe; throws std::invalid_argument for a negative id or one already present.
  void add(KeyframeId id, const BowVector& bow);
  /// Removes a keyframe (e.g. culled by the mapper); no-op when absent.
  void remove(KeyframeId id);
  void clear();
  size_t size() const;
  bool contains(KeyframeId id) const;
  /// The stored BoW vector of a keyframe (empty when absent).
  BowVector bow(KeyframeId id) const;
  /// L1 score between two stored keyframes (0 when either is absent).
  double score(KeyframeId a, KeyframeId b) const;

  /// Best candidates for `bow`: keyframes for which `exclude(id)` is false, with
  /// score >= min_score and, when reference_score > 0, score / reference_score >= min_normalised.
  /// Sorted by score (ties: smaller id first). Deterministic.
  std::vector<PlaceCandidate> query(const BowVector& bow, const PlaceQueryOptions& options = {},
                                    double reference_score = 0.0,
                                    const std::function<bool(KeyframeId)>& exclude = {}) const;
  /// Convenience: excludes a set of ids.
  std::vector<PlaceCandidate> query(const BowVector& bow, const PlaceQueryOptions& options,
                                    double reference_score,
                                    const std::unordered_set<KeyframeId>& excluded) const;

 private:
  struct Posting {
    uint32_t slot;  ///< dense keyframe slot
    float weight;
  };
  mutable std::mutex mutex_;
  std::vector<std::vector<Posting>> inverted_;  ///< word id -> postings
  std::vector<KeyframeId> slot_id_;             ///< slot -> keyframe id (-1 for removed)
  std::vector<BowVector> slot_bow_;
  std::unordered_map<KeyframeId, uint32_t> id_slot_;
  size_t live_ = 0;
  mutable std::vector<float> acc_;              ///< query scratch (guarded by mutex_)
  mutable std::vector<uint16_t> shared_;
  mutable std::vector<uint32_t> touched_;
};

}  // namespace dsmloop
