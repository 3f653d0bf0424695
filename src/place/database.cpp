#include "dsmloop/place/database.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace dsmloop {

void PlaceQueryOptions::check() const {
  requireOption(top_n >= 1, "place.top_n", "must be >= 1");
  requireOption(std::isfinite(min_score) && min_score >= 0 && min_score <= 1, "place.min_score",
                "must be in [0, 1]");
  requireOption(std::isfinite(min_normalised) && min_normalised >= 0, "place.min_normalised",
                "must be >= 0");
}

void KeyframeDatabase::add(KeyframeId id, const BowVector& bow) {
  if (id < 0) throw std::invalid_argument("KeyframeDatabase::add: negative keyframe id " + std::to_string(id));
  std::lock_guard<std::mutex> lock(mutex_);
  if (id_slot_.count(id)) throw std::invalid_argument("KeyframeDatabase::add: keyframe " + std::to_string(id) + " already present");
  const uint32_t slot = static_cast<uint32_t>(slot_id_.size());
  slot_id_.push_back(id);
  slot_bow_.push_back(bow);
  id_slot_[id] = slot;
  ++live_;
  for (const auto& [w, v] : bow) {
    if (w >= inverted_.size()) inverted_.resize(static_cast<size_t>(w) + 1);
    inverted_[w].push_back({slot, v});
  }
}

void KeyframeDatabase::remove(KeyframeId id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = id_slot_.find(id);
  if (it == id_slot_.end()) return;
  const uint32_t slot = it->second;
  for (const auto& [w, v] : slot_bow_[slot]) {
    auto& list = inverted_[w];
    list.erase(std::remove_if(list.begin(), list.end(), [&](const Posting& p) { return p.slot == slot; }),
               list.end());
  }
  slot_bow_[slot].clear();
  slot_bow_[slot].shrink_to_fit();
  slot_id_[slot] = -1;
  id_slot_.erase(it);
  --live_;
}

void KeyframeDatabase::clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  inverted_.clear();
  slot_id_.clear();
  slot_bow_.clear();
  id_slot_.clear();
  live_ = 0;
}

size_t KeyframeDatabase::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return live_;
}

bool KeyframeDatabase::contains(KeyframeId id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return id_slot_.count(id) > 0;
}

BowVector KeyframeDatabase::bow(KeyframeId id) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = id_slot_.find(id);
  return it == id_slot_.end() ? BowVector{} : slot_bow_[it->second];
}

double KeyframeDatabase::score(KeyframeId a, KeyframeId b) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto ia = id_slot_.find(a), ib = id_slot_.find(b);
  if (ia == id_slot_.end() || ib == id_slot_.end()) return 0.0;
  return Vocabulary::score(slot_bow_[ia->second], slot_bow_[ib->second]);
}

std::vector<PlaceCandidate> KeyframeDatabase::query(const BowVector& bow,
                                                    const PlaceQueryOptions& options,
                                                    double reference_score,
                                                    const std::function<bool(KeyframeId)>& exclude) const {
  options.check();
  std::lock_guard<std::mutex> lock(mutex_);
  acc_.resize(slot_id_.size(), 0.f);
  shared_.resize(slot_id_.size(), 0);
  touched_.clear();
  for (const auto& [w, qv] : bow) {
    if (w >= inverted_.size()) continue;
    for (const Posting& p : inverted_[w]) {
      if (shared_[p.slot] == 0) touched_.push_back(p.slot);
      acc_[p.slot] += std::min(qv, p.weight);
      if (shared_[p.slot] < UINT16_MAX) ++shared_[p.slot];
    }
  }
  std::vector<PlaceCandidate> out;
  const bool normalise = reference_score > 0;
  for (uint32_t slot : touched_) {
    const double s = std::min(1.0, static_cast<double>(acc_[slot]));
    const int shared = shared_[slot];
    acc_[slot] = 0.f;
    shared_[slot] = 0;
    const KeyframeId id = slot_id_[slot];
    if (id < 0 || s < options.min_score) continue;
    const double n = normalise ? s / reference_score : s;
    if (normalise && n < options.min_normalised) continue;
    if (exclude && exclude(id)) continue;
    out.push_back({id, s, n, shared});
  }
  auto better = [](const PlaceCandidate& a, const PlaceCandidate& b) {
    return a.score != b.score ? a.score > b.score : a.id < b.id;
  };
  const size_t n = std::min(out.size(), static_cast<size_t>(options.top_n));
  std::partial_sort(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(n), out.end(), better);
  out.resize(n);
  return out;
}

std::vector<PlaceCandidate> KeyframeDatabase::query(const BowVector& bow,
                                                    const PlaceQueryOptions& options,
                                                    double reference_score,
                                                    const std::unordered_set<KeyframeId>& excluded) const {
  return query(bow, options, reference_score,
               [&](KeyframeId id) { return excluded.count(id) > 0; });
}

}  // namespace dsmloop
