#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/atomic_file.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>

#include "dsmloop/util/error.h"

namespace dsmloop {

static_assert(std::endian::native == std::endian::little, "the vocabulary format is little endian");

namespace {

constexpr char kMagic[8] = {'D', 'S', 'M', 'L', 'P', 'V', 'O', 'C'};
constexpr uint32_t kVersion = 1;
constexpr size_t kNodeBytes = 4 + 32 + 4;
constexpr size_t kHeaderBytes = 8 + 6 * 4;

uint64_t splitmix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

/// Majority of each bit over a set of descriptors (ties -> 0).
OrbDescriptor majority(const std::vector<OrbDescriptor>& all, const uint32_t* idx, size_t n) {
  uint32_t counts[256] = {0};
  for (size_t i = 0; i < n; ++i) {
    const OrbDescriptor& d = all[idx[i]];
    for (int w = 0; w < 4; ++w) {
      uint64_t x = d[static_cast<size_t>(w)];
      while (x) {
        ++counts[w * 64 + std::countr_zero(x)];
        x &= x - 1;
      }
    }
  }
  OrbDescriptor m{};
  for (int b = 0; b < 256; ++b)
    if (2 * static_cast<size_t>(counts[b]) > n) m[static_cast<size_t>(b / 64)] |= 1ull << (b % 64);
  return m;
}

struct Cluster {
  OrbDescriptor center;
  std::vector<uint32_t> members;
};

/// Hamming k-medians (k-majority) of `members` with k-means++ seeding. Returns 1..k non-empty
/// clusters (fewer when the descriptors have fewer distinct values).
std::vector<Cluster> kMajority(const std::vector<OrbDescriptor>& all,
                               const std::vector<uint32_t>& members, int k, int max_iterations,
                               uint64_t seed) {
  std::mt19937_64 rng(seed);
  const size_t n = members.size();
  std::vector<OrbDescriptor> centers;
  centers.push_back(all[members[rng() % n]]);
  std::vector<uint32_t> dmin(n);
  for (size_t i = 0; i < n; ++i) dmin[i] = static_cast<uint32_t>(hammingDistance(all[members[i]], centers[0]));
  while (static_cast<int>(centers.size()) < k) {
    uint64_t total = 0;
    for (uint32_t d : dmin) total += static_cast<uint64_t>(d) * d;
    if (total == 0) break;  // every descriptor equals a center
    uint64_t r = rng() % total;
    size_t pick = 0;
    for (; pick < n; ++pick) {
      const uint64_t w = static_cast<uint64_t>(dmin[pick]) * dmin[pick];
      if (r < w) break;
      r -= w;
    }
    if (pick >= n) pick = n - 1;
    centers.push_back(all[members[pick]]);
    for (size_t i = 0; i < n; ++i)
      dmin[i] = std::min(dmin[i], static_cast<uint32_t>(hammingDistance(all[members[i]], centers.back())));
  }
  const size_t kc = centers.size();
  std::vector<uint32_t> assign(n, UINT32_MAX);
  std::vector<std::vector<uint32_t>> groups(kc);
  for (int it = 0; it < std::max(1, max_iterations); ++it) {
    bool changed = false;
    for (size_t i = 0; i < n; ++i) {
      const OrbDescriptor& d = all[members[i]];
      uint32_t best = 0;
      int bestd = hammingDistance(d, centers[0]);
      for (size_t c = 1; c < kc; ++c) {
        const int dc = hammingDistance(d, centers[c]);
        if (dc < bestd) { bestd = dc; best = static_cast<uint32_t>(c); }
      }
      if (assign[i] != best) { assign[i] = best; changed = true; }
    }
    for (auto& g : groups) g.clear();
    for (size_t i = 0; i < n; ++i) groups[assign[i]].push_back(members[i]);
    if (!changed && it > 0) break;
    bool moved = false;
    for (size_t c = 0; c < kc; ++c) {
      if (groups[c].empty()) continue;
      const OrbDescriptor m = majority(all, groups[c].data(), groups[c].size());
      if (m != centers[c]) { centers[c] = m; moved = true; }
    }
    if (!moved) break;
  }
  std::vector<Cluster> out;
  for (size_t c = 0; c < kc; ++c)
    if (!groups[c].empty()) out.push_back({centers[c], std::move(groups[c])});
  return out;
}

void put32(std::vector<char>& b, uint32_t v) {
  char t[4];
  std::memcpy(t, &v, 4);
  b.insert(b.end(), t, t + 4);
}

uint32_t get32(const char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

}  // namespace

uint64_t fnv1a64(const void* data, size_t size, uint64_t h) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
  return h;
}

void VocabularyOptions::check() const {
  requireOption(k >= 2 && k <= 64, "vocab.k", "must be in [2, 64]");
  requireOption(L >= 1 && L <= 10, "vocab.L", "must be in [1, 10]");
  requireOption(std::pow(static_cast<double>(k), L) <= 2e7, "vocab.k/L", "k^L must be <= 2e7 words");
  requireOption(max_iterations >= 1 && max_iterations <= 1000, "vocab.max_iterations",
                "must be in [1, 1000]");
}

void Vocabulary::finalizeStructure() {
  for (auto& n : nodes_) { n.children = 0; n.first_child = 0; n.word = -1; }
  words_.clear();
  for (size_t i = 1; i < nodes_.size(); ++i) {
    Node& p = nodes_[nodes_[i].parent];
    if (p.children == 0) p.first_child = static_cast<uint32_t>(i);
    ++p.children;
    nodes_[i].depth = static_cast<uint8_t>(p.depth + 1);
  }
  for (size_t i = 0; i < nodes_.size(); ++i) {
    if (nodes_[i].children == 0) {
      nodes_[i].word = static_cast<int32_t>(words_.size());
      words_.push_back(static_cast<NodeId>(i));
    }
  }
}

Vocabulary Vocabulary::train(const std::vector<std::vector<OrbDescriptor>>& images,
                             const VocabularyOptions& options,
                             const std::function<void(size_t, size_t)>& progress) {
  options.check();
  std::vector<OrbDescriptor> all;
  for (const auto& im : images) all.insert(all.end(), im.begin(), im.end());
  if (all.empty()) throw InputError("vocabulary training: no descriptors in the training images");
  if (all.size() > UINT32_MAX) throw InputError("vocabulary training: too many descriptors");

  Vocabulary voc;
  voc.k_ = options.k;
  voc.L_ = options.L;
  voc.nodes_.emplace_back();  // root
  struct Work {
    uint32_t node;
    std::vector<uint32_t> members;
  };
  std::deque<Work> queue;
  {
    std::vector<uint32_t> m(all.size());
    for (size_t i = 0; i < m.size(); ++i) m[i] = static_cast<uint32_t>(i);
    queue.push_back({0, std::move(m)});
  }
  size_t done = 0;
  while (!queue.empty()) {
    Work w = std::move(queue.front());
    queue.pop_front();
    const int depth = voc.nodes_[w.node].depth;
    if (depth >= options.L) {
      done += w.members.size();
      if (progress) progress(done, all.size());
      continue;
    }
    std::vector<Cluster> clusters;
    if (w.members.size() <= static_cast<size_t>(options.k)) {
      // Few descriptors: each distinct one becomes a leaf.
      std::vector<uint32_t> m = w.members;
      std::stable_sort(m.begin(), m.end(), [&](uint32_t a, uint32_t b) { return all[a] < all[b]; });
      for (uint32_t i : m) {
        if (!clusters.empty() && clusters.back().center == all[i]) clusters.back().members.push_back(i);
        else clusters.push_back({all[i], {i}});
      }
      if (clusters.size() == 1) clusters.clear();
    } else {
      clusters = kMajority(all, w.members, options.k, options.max_iterations,
                           splitmix64(options.seed ^ splitmix64(w.node)));
      if (clusters.size() == 1) clusters.clear();  // all identical: this node is a leaf
    }
    if (clusters.empty()) {
      done += w.members.size();
      if (progress) progress(done, all.size());
      continue;
    }
    const bool leaves = w.members.size() <= static_cast<size_t>(options.k);
    for (Cluster& c : clusters) {
      Node n;
      n.descriptor = c.center;
      n.parent = w.node;
      n.depth = static_cast<uint8_t>(depth + 1);
      const uint32_t id = static_cast<uint32_t>(voc.nodes_.size());
      voc.nodes_.push_back(n);
      if (leaves) {
        done += c.members.size();
      } else {
        queue.push_back({id, std::move(c.members)});
      }
    }
    if (leaves && progress) progress(done, all.size());
  }
  voc.finalizeStructure();

  // IDF weights from the training images.
  std::vector<uint32_t> image_count(voc.words_.size(), 0), last_seen(voc.words_.size(), UINT32_MAX);
  uint32_t n_images = 0;
  for (size_t im = 0; im < images.size(); ++im) {
    if (images[im].empty()) continue;
    ++n_images;
    for (const OrbDescriptor& d : images[im]) {
      const WordId wid = voc.transform(d);
      if (last_seen[wid] != im) { last_seen[wid] = static_cast<uint32_t>(im); ++image_count[wid]; }
    }
  }
  voc.weights_.resize(voc.words_.size());
  for (size_t w = 0; w < voc.words_.size(); ++w) {
    const double nw = std::max<uint32_t>(1, image_count[w]);
    voc.weights_[w] = static_cast<float>(std::log(static_cast<double>(n_images) / nw));
  }
  return voc;
}

namespace {
/// The child of node `cur` nearest to `d` in Hamming distance (the first on ties).
inline uint32_t closestChild(const Vocabulary::Node* nodes, uint32_t cur, const OrbDescriptor& d) {
  const uint32_t b = nodes[cur].first_child, e = b + nodes[cur].children;
  uint32_t best = b;
  int bestd = hammingDistance(d, nodes[b].descriptor);
  for (uint32_t c = b + 1; c < e; ++c) {
    const int dc = hammingDistance(d, nodes[c].descriptor);
    if (dc < bestd) { bestd = dc; best = c; }
  }
  return best;
}
}  // namespace

WordId Vocabulary::transform(const OrbDescriptor& d) const {
  if (nodes_.empty()) throw std::logic_error("Vocabulary::transform on an empty vocabulary");
  const Node* nodes = nodes_.data();
  uint32_t cur = 0;
  while (nodes[cur].children) {
    cur = closestChild(nodes, cur, d);
  }
  return static_cast<WordId>(nodes[cur].word);
}

void Vocabulary::transform(const std::vector<OrbDescriptor>& descriptors, BowVector& bow,
                           FeatureVector* features, int feature_depth) const {
  if (nodes_.empty()) throw std::logic_error("Vocabulary::transform on an empty vocabulary");
  bow.clear();
  if (features) features->clear();
  const int fdepth = std::clamp(feature_depth, 1, std::max(1, L_));
  const Node* nodes = nodes_.data();
  std::vector<std::pair<WordId, float>> raw;
  raw.reserve(descriptors.size());
  std::vector<std::pair<NodeId, uint32_t>> fraw;
  if (features) fraw.reserve(descriptors.size());
  for (size_t i = 0; i < descriptors.size(); ++i) {
    const OrbDescriptor& d = descriptors[i];
    uint32_t cur = 0, at_depth = 0;
    while (nodes[cur].children) {
      cur = closestChild(nodes, cur, d);
      if (nodes[cur].depth <= fdepth) at_depth = cur;
    }
    const WordId w = static_cast<WordId>(nodes[cur].word);
    if (weights_[w] > 0) raw.emplace_back(w, weights_[w]);
    if (features) fraw.emplace_back(at_depth, static_cast<uint32_t>(i));
  }
  std::sort(raw.begin(), raw.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  double sum = 0;
  for (const auto& [w, v] : raw) {
    if (!bow.empty() && bow.back().first == w) bow.back().second += v;
    else bow.emplace_back(w, v);
    sum += v;
  }
  if (sum > 0) {
    const float inv = static_cast<float>(1.0 / sum);
    for (auto& e : bow) e.second *= inv;
  }
  if (features) {
    std::sort(fraw.begin(), fraw.end());
    for (const auto& [node, idx] : fraw) {
      if (features->empty() || features->back().first != node) features->push_back({node, {}});
      features->back().second.push_back(idx);
    }
  }
}

double Vocabulary::score(const BowVector& a, const BowVector& b) {
  // For L1-normalised vectors 1 - 0.5 |a - b|_1 = sum over shared words of min(a_w, b_w).
  double s = 0;
  auto ia = a.begin(), ib = b.begin();
  while (ia != a.end() && ib != b.end()) {
    if (ia->first < ib->first) ++ia;
    else if (ib->first < ia->first) ++ib;
    else {
      s += std::min(ia->second, ib->second);
      ++ia;
      ++ib;
    }
  }
  return std::clamp(s, 0.0, 1.0);
}

void Vocabulary::save(const std::string& path) const {
  if (nodes_.empty()) throw InputError(path, "cannot save an empty vocabulary");
  std::vector<char> b;
  b.reserve(kHeaderBytes + provenance_.size() + nodes_.size() * kNodeBytes + 8);
  b.insert(b.end(), kMagic, kMagic + 8);
  put32(b, kVersion);
  put32(b, static_cast<uint32_t>(k_));
  put32(b, static_cast<uint32_t>(L_));
  put32(b, static_cast<uint32_t>(nodes_.size()));
  put32(b, static_cast<uint32_t>(words_.size()));
  put32(b, static_cast<uint32_t>(provenance_.size()));
  b.insert(b.end(), provenance_.begin(), provenance_.end());
  for (size_t i = 1; i < nodes_.size(); ++i) {
    put32(b, nodes_[i].parent);
    const char* d = reinterpret_cast<const char*>(nodes_[i].descriptor.data());
    b.insert(b.end(), d, d + 32);
    float w = nodes_[i].word >= 0 ? weights_[static_cast<size_t>(nodes_[i].word)] : 0.f;
    uint32_t wb;
    std::memcpy(&wb, &w, 4);
    put32(b, wb);
  }
  const uint64_t h = fnv1a64(b.data(), b.size());
  char t[8];
  std::memcpy(t, &h, 8);
  b.insert(b.end(), t, t + 8);
  writeFileAtomic(path, std::string(b.begin(), b.end()), true);
}

Vocabulary Vocabulary::load(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open vocabulary file");
  const std::vector<char> b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return fromBytes(b, path);
}

Vocabulary Vocabulary::fromBytes(const std::vector<char>& b, const std::string& path) {
  if (b.size() < 8 || std::memcmp(b.data(), kMagic, 8) != 0)
    throw InputError(path, "not a dsmloop vocabulary file (bad magic)");
  if (b.size() < kHeaderBytes)
    throw InputError(path, "truncated vocabulary file (" + std::to_string(b.size()) + " bytes)");
  const uint32_t version = get32(b.data() + 8);
  if (version != kVersion)
    throw InputError(path, "unsupported vocabulary version " + std::to_string(version) +
                               " (this program reads version " + std::to_string(kVersion) + ")");
  const uint32_t k = get32(b.data() + 12), L = get32(b.data() + 16), n_nodes = get32(b.data() + 20),
                 n_words = get32(b.data() + 24), prov_len = get32(b.data() + 28);
  const uint64_t expected = kHeaderBytes + static_cast<uint64_t>(prov_len) +
                            (n_nodes == 0 ? 0 : static_cast<uint64_t>(n_nodes - 1) * kNodeBytes) + 8;
  if (b.size() < expected)
    throw InputError(path, "truncated vocabulary file (" + std::to_string(b.size()) + " of " +
                               std::to_string(expected) + " bytes)");
  if (b.size() > expected)
    throw InputError(path, "corrupt vocabulary file (" + std::to_string(b.size() - expected) +
                               " trailing bytes)");
  uint64_t stored;
  std::memcpy(&stored, b.data() + expected - 8, 8);
  if (fnv1a64(b.data(), expected - 8) != stored)
    throw InputError(path, "corrupt vocabulary file (checksum mismatch)");
  if (k < 2 || k > 64 || L < 1 || L > 10 || n_nodes < 2)
    throw InputError(path, "corrupt vocabulary file (bad shape k=" + std::to_string(k) +
                               " L=" + std::to_string(L) + " nodes=" + std::to_string(n_nodes) + ")");
  Vocabulary voc;
  voc.k_ = static_cast<int>(k);
  voc.L_ = static_cast<int>(L);
  voc.provenance_.assign(b.data() + kHeaderBytes, prov_len);
  voc.nodes_.resize(n_nodes);
  std::vector<float> node_weight(n_nodes, 0.f);
  const char* p = b.data() + kHeaderBytes + prov_len;
  for (uint32_t i = 1; i < n_nodes; ++i, p += kNodeBytes) {
    Node& n = voc.nodes_[i];
    n.parent = get32(p);
    std::memcpy(n.descriptor.data(), p + 4, 32);
    std::memcpy(&node_weight[i], p + 36, 4);
    if (n.parent >= i)
      throw InputError(path, "corrupt vocabulary file (node " + std::to_string(i) + " has parent " +
                                 std::to_string(n.parent) + ")");
    if (i > 1 && n.parent < voc.nodes_[i - 1].parent)
      throw InputError(path, "corrupt vocabulary file (nodes not in breadth-first order)");
    // Weights are IDFs, log(N / n_w) with N <= 2^32 training images (train() refuses more): 0 or
    // within [log(2^32 / (2^32 - 1)), log(2^32)] = [2.3e-10, 22.2]. A tiny one made the BoW
    // normalisation 1 / sum overflow, a huge one (1.7e38) the sum itself: infinite or NaN scores.
    constexpr float kMinWeight = 1e-10f, kMaxWeight = 23.f;
    if (!(node_weight[i] == 0 || (node_weight[i] >= kMinWeight && node_weight[i] <= kMaxWeight)))
      throw InputError(path, "corrupt vocabulary file (bad weight at node " + std::to_string(i) + ")");
  }
  voc.finalizeStructure();
  // Children of a node must be contiguous and the tree no deeper than L.
  for (uint32_t i = 1; i < n_nodes; ++i) {
    const Node& par = voc.nodes_[voc.nodes_[i].parent];
    if (i < par.first_child || i >= par.first_child + par.children)
      throw InputError(path, "corrupt vocabulary file (children not contiguous)");
    if (voc.nodes_[i].depth > L)
      throw InputError(path, "corrupt vocabulary file (tree deeper than L)");
    if (voc.nodes_[i].children == 1)
      throw InputError(path, "corrupt vocabulary file (node with a single child)");
  }
  if (voc.words_.size() != n_words)
    throw InputError(path, "corrupt vocabulary file (" + std::to_string(voc.words_.size()) +
                               " leaves but the header says " + std::to_string(n_words) + " words)");
  voc.weights_.resize(voc.words_.size());
  for (size_t w = 0; w < voc.words_.size(); ++w) voc.weights_[w] = node_weight[voc.words_[w]];
  return voc;
}

std::string findDefaultVocabulary(const std::string& source_dir) {
  namespace fs = std::filesystem;
  std::vector<fs::path> dirs;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path d = exe.parent_path();
    dirs.push_back(d / ".." / ".." / "data" / "vocab");
    dirs.push_back(d / ".." / "data" / "vocab");
    dirs.push_back(d / ".." / "share" / "dsmloop" / "vocab");
  }
  if (!source_dir.empty()) dirs.push_back(fs::path(source_dir) / "data" / "vocab");
  dirs.emplace_back("/usr/local/share/dsmloop/vocab");
  dirs.emplace_back("/usr/share/dsmloop/vocab");
  for (const fs::path& d : dirs) {
    const fs::path f = d / "default.dsmvoc";
    if (fs::is_regular_file(f, ec)) return fs::weakly_canonical(f, ec).string();
  }
  return "";
}

std::string defaultVocabularyPath(const std::string& source_dir) {
  const std::string p = findDefaultVocabulary(source_dir);
  if (p.empty())
    throw InputError("default vocabulary data/vocab/default.dsmvoc not found (looked next to the "
                     "executable, in the source tree and in /usr/{local/,}share/dsmloop/vocab); "
                     "pass --vocab FILE");
  return p;
}

}  // namespace dsmloop
