#include "dsmloop/system/map_file.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <type_traits>

#include "dsmloop/io/image_header.h"
#include "dsmloop/util/atomic_file.h"
#include "dsmloop/system/system.h"
#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {

constexpr char kMagic[8] = {'D', 'S', 'M', 'L', 'M', 'A', 'P', '\n'};
constexpr size_t kHeaderBytes = 8 + 4 + 4 + 8 + 8;
constexpr int kMaxSide = 32768;

class Writer {
 public:
  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const char*>(&v);
    bytes.insert(bytes.end(), p, p + sizeof v);
  }
  void putBytes(const void* data, size_t n) {
    put<uint64_t>(n);
    const auto* p = static_cast<const char*>(data);
    bytes.insert(bytes.end(), p, p + n);
  }
  std::vector<char> bytes;
};

class Reader {
 public:
  Reader(const std::string& path, const char* data, size_t size) : path_(path), data_(data), size_(size) {}
  template <class T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    need(sizeof(T));
    T v;
    std::memcpy(&v, data_ + at_, sizeof v);
    at_ += sizeof v;
    return v;
  }
  double finite() {
    const double v = get<double>();
    if (!std::isfinite(v)) fail("a number that is not finite");
    return v;
  }
  float finiteF() {
    const float v = get<float>();
    if (!std::isfinite(v)) fail("a number that is not finite");
    return v;
  }
  /// A count of elements of at least `min_bytes` each: never more than the bytes left allow.
  size_t count(size_t min_bytes) {
    const uint64_t n = get<uint64_t>();
    if (min_bytes > 0 && n > (size_ - at_) / min_bytes) fail("a count beyond the file's end");
    return static_cast<size_t>(n);
  }
  std::vector<uint8_t> bytes() {
    const size_t n = count(1);
    std::vector<uint8_t> b(data_ + at_, data_ + at_ + n);
    at_ += n;
    return b;
  }
  bool done() const { return at_ == size_; }
  [[noreturn]] void fail(const std::string& what) const {
    throw InputError(path_, "corrupt map file (" + what + " at payload byte " + std::to_string(at_) + ")");
  }

 private:
  void need(size_t n) {
    if (size_ - at_ < n) fail("truncated");
  }
  const std::string& path_;
  const char* data_;
  size_t size_, at_ = 0;
};

void putPose(Writer& w, const SE3& T) {
  const Vec3& t = T.translation();
  const Quat& q = T.quat();
  for (double x : {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}) w.put(x);
}

SE3 getPose(Reader& r) {
  double v[7];
  for (double& x : v) x = r.finite();
  const Quat q(v[6], v[3], v[4], v[5]);
  if (std::abs(q.norm() - 1.0) > 1e-6) r.fail("a rotation that is not a unit quaternion");
  return SE3(q, Vec3(v[0], v[1], v[2]));
}

}  // namespace

uint64_t vocabularyFingerprint(const Vocabulary& v) {
  uint64_t h = fnv1a64(nullptr, 0);
  const int k = v.k(), L = v.L();
  const uint64_t words = v.numWords();
  h = fnv1a64(&k, sizeof k, h);
  h = fnv1a64(&L, sizeof L, h);
  h = fnv1a64(&words, sizeof words, h);
  for (size_t w = 0; w < v.numWords(); ++w) {
    const float weight = v.wordWeight(static_cast<WordId>(w));
    h = fnv1a64(&weight, sizeof weight, h);
  }
  for (const Vocabulary::Node& n : v.nodes()) {
    h = fnv1a64(n.descriptor.data(), sizeof n.descriptor, h);
    h = fnv1a64(&n.parent, sizeof n.parent, h);
  }
  return h == 0 ? 1 : h;  // 0 means "no database"
}

void writeMapFile(const std::string& path, const Map& map, const PinholeCamera& camera, const KeyframeDatabase* database,
                  uint64_t vocabulary_fingerprint, const std::vector<std::pair<int, int>>& loops) {
  Writer w;
  w.put<int32_t>(camera.width), w.put<int32_t>(camera.height);
  for (double x : {camera.fx, camera.fy, camera.cx, camera.cy}) w.put(x);
  w.put<uint64_t>(database ? vocabulary_fingerprint : 0);
  w.put<uint64_t>(map.size());
  for (size_t i = 0; i < map.size(); ++i) {
    const Keyframe& k = map.keyframe(i);
    w.put<int32_t>(k.id), w.put<uint64_t>(k.frame_index), w.put<int64_t>(k.t_ns);
    putPose(w, k.T_world_cam);
    w.put(k.light.a), w.put(k.light.b), w.put(k.exposure);
    w.put<uint8_t>(k.fixed), w.put<uint64_t>(k.last_used), w.put<int32_t>(k.segment);
    // The image as the map keeps it: its compressed form when it has one, else compressed now.
    std::shared_ptr<const CompactImage> img = k.compact_image;
    if (!img && !k.image.empty()) img = CompactImage::encode(k.image);
    if (!img) {
      w.put<uint8_t>(0);
    } else if (!img->png().empty()) {
      w.put<uint8_t>(1), w.put<int32_t>(img->width()), w.put<int32_t>(img->height());
      w.putBytes(img->png().data(), img->png().size());
    } else {
      const cv::Mat raw = img->raw().isContinuous() ? img->raw() : img->raw().clone();
      if (raw.type() != CV_32FC1) throw InputError(path, "cannot save a keyframe image of OpenCV type " + std::to_string(raw.type()));
      w.put<uint8_t>(2), w.put<int32_t>(raw.cols), w.put<int32_t>(raw.rows);
      w.putBytes(raw.data, raw.total() * raw.elemSize());
    }
    w.put<uint64_t>(k.points.size());
    for (const MapPoint& p : k.points) {
      w.put(p.u), w.put(p.v), w.put(p.idepth);
      for (float x : p.intensity) w.put(x);
      for (float x : p.weight) w.put(x);
      w.put(p.grad_sq), w.put<uint8_t>(p.is_corner), w.put<int32_t>(p.corner_index), w.put<uint8_t>(p.outlier),
          w.put<int32_t>(p.observations);
    }
    w.put<uint64_t>(k.corners.size());
    for (const KeyframeCorner& c : k.corners) {
      w.put(c.u), w.put(c.v), w.put(c.angle), w.put<int32_t>(c.octave);
      for (uint64_t d : c.descriptor) w.put(d);
    }
    w.put<uint64_t>(k.place_candidates.size());
    for (const auto& [id, score] : k.place_candidates) w.put<int32_t>(id), w.put(score);
  }
  std::vector<std::pair<int64_t, BowVector>> bows;
  if (database)
    for (size_t i = 0; i < map.size(); ++i)
      if (database->contains(map.keyframe(i).id)) bows.emplace_back(map.keyframe(i).id, database->bow(map.keyframe(i).id));
  w.put<uint64_t>(bows.size());
  for (const auto& [id, bow] : bows) {
    w.put<int64_t>(id), w.put<uint64_t>(bow.size());
    for (const auto& [word, weight] : bow) w.put<uint32_t>(static_cast<uint32_t>(word)), w.put(weight);
  }
  w.put<uint64_t>(loops.size());
  for (const auto& [a, b] : loops) w.put<int32_t>(a), w.put<int32_t>(b);

  Writer head;
  for (char c : kMagic) head.put(c);
  head.put<uint32_t>(kMapFileVersion), head.put<uint32_t>(kPatternSize);
  head.put<uint64_t>(w.bytes.size()), head.put<uint64_t>(fnv1a64(w.bytes.data(), w.bytes.size()));
  AtomicFile file(path, true);
  file.stream().write(head.bytes.data(), static_cast<std::streamsize>(head.bytes.size()));
  file.stream().write(w.bytes.data(), static_cast<std::streamsize>(w.bytes.size()));
  file.commit();
}

MapFile readMapFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open the map file");
  const std::vector<char> all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path, "cannot read the map file");
  return parseMapFile(all, path);
}

MapFile parseMapFile(const std::vector<char>& all, const std::string& path) {
  if (all.size() < 8 || std::memcmp(all.data(), kMagic, 8) != 0) throw InputError(path, "not a dsmloop map file");
  if (all.size() < kHeaderBytes) throw InputError(path, "truncated map file (no whole header)");
  Reader h(path, all.data() + 8, kHeaderBytes - 8);
  const uint32_t version = h.get<uint32_t>(), pattern = h.get<uint32_t>();
  const uint64_t payload = h.get<uint64_t>(), checksum = h.get<uint64_t>();
  if (version != kMapFileVersion)
    throw InputError(path, "map file version " + std::to_string(version) + " (this dsmloop reads version " + std::to_string(kMapFileVersion) + ")");
  if (pattern != static_cast<uint32_t>(kPatternSize)) throw InputError(path, "map file of another point pattern size (" + std::to_string(pattern) + ")");
  const uint64_t have = all.size() - kHeaderBytes;
  if (have < payload)
    throw InputError(path, "truncated map file (" + std::to_string(have) + " of " + std::to_string(payload) + " payload bytes)");
  if (have > payload)
    throw InputError(path, "map file longer than its header says (" + std::to_string(have) + " payload bytes, not " + std::to_string(payload) + ")");
  const char* data = all.data() + kHeaderBytes;
  if (fnv1a64(data, payload) != checksum) throw InputError(path, "corrupt map file (checksum mismatch)");

  Reader r(path, data, payload);
  MapFile m;
  m.camera.width = r.get<int32_t>(), m.camera.height = r.get<int32_t>();
  m.camera.fx = r.finite(), m.camera.fy = r.finite(), m.camera.cx = r.finite(), m.camera.cy = r.finite();
  if (m.camera.width <= 0 || m.camera.height <= 0 || m.camera.width > kMaxSide || m.camera.height > kMaxSide || m.camera.fx <= 0 ||
      m.camera.fy <= 0)
    r.fail("a camera of no size or focal length");
  m.vocabulary_fingerprint = r.get<uint64_t>();
  const size_t nk = r.count(100);
  for (size_t i = 0; i < nk; ++i) {
    auto k = std::make_unique<Keyframe>();
    k->id = r.get<int32_t>(), k->frame_index = r.get<uint64_t>(), k->t_ns = r.get<int64_t>();
    if (k->id != static_cast<int>(i)) r.fail("keyframe ids out of order");
    k->T_world_cam = getPose(r);
    k->light.a = r.finite(), k->light.b = r.finite(), k->exposure = r.finite();
    k->fixed = r.get<uint8_t>() != 0, k->last_used = r.get<uint64_t>(), k->segment = r.get<int32_t>();
    const uint8_t kind = r.get<uint8_t>();
    if (kind == 1 || kind == 2) {
      const int w = r.get<int32_t>(), ht = r.get<int32_t>();
      if (w != m.camera.width || ht != m.camera.height) r.fail("a keyframe image of another size than the camera's");
      std::vector<uint8_t> b = r.bytes();
      if (kind == 1) {
        // The header first (a PNG that says it is huge is not decoded), then the pixels once.
        ImageHeader ih;
        std::string problem;
        if (!readImageHeader(b, ih, problem) || ih.format != "PNG" || ih.width != w || ih.height != ht)
          r.fail("a keyframe image that is not a PNG of the camera's size" + (problem.empty() ? "" : " (" + problem + ")"));
        k->compact_image = CompactImage::fromPng(std::move(b), w, ht);
        try {
          (void)k->compact_image->decode();
        } catch (const std::exception&) {
          r.fail("a keyframe image that does not decode");
        }
      } else {
        if (b.size() != static_cast<size_t>(w) * ht * sizeof(float)) r.fail("a float keyframe image of the wrong size");
        cv::Mat raw(ht, w, CV_32FC1);
        std::memcpy(raw.data, b.data(), b.size());
        k->compact_image = CompactImage::fromRaw(raw);
      }
    } else if (kind != 0) {
      r.fail("an unknown image kind");
    }
    const size_t np = r.count(12 + 8 * kPatternSize + 14);
    k->points.resize(np);
    for (MapPoint& p : k->points) {
      p.u = r.finiteF(), p.v = r.finiteF(), p.idepth = r.finiteF();
      if (!(p.idepth > 0)) r.fail("a point with an inverse depth <= 0");
      for (float& x : p.intensity) x = r.finiteF();
      for (float& x : p.weight) x = r.finiteF();
      p.grad_sq = r.finiteF(), p.is_corner = r.get<uint8_t>() != 0, p.corner_index = r.get<int32_t>(), p.outlier = r.get<uint8_t>() != 0,
      p.observations = r.get<int32_t>();
    }
    const size_t nc = r.count(16 + 32);
    k->corners.resize(nc);
    for (KeyframeCorner& c : k->corners) {
      c.u = r.finiteF(), c.v = r.finiteF(), c.angle = r.finiteF(), c.octave = r.get<int32_t>();
      for (uint64_t& d : c.descriptor) d = r.get<uint64_t>();
    }
    for (const MapPoint& p : k->points)
      if (p.is_corner && (p.corner_index < 0 || static_cast<size_t>(p.corner_index) >= nc)) r.fail("a point naming a corner that is not there");
    const size_t npc = r.count(12);
    for (size_t j = 0; j < npc; ++j) {
      const int id = r.get<int32_t>();
      const double score = r.finite();
      if (id < 0 || static_cast<size_t>(id) >= i) r.fail("a place candidate that is not an older keyframe");
      k->place_candidates.emplace_back(id, score);
    }
    m.keyframes.push_back(std::move(k));
  }
  const size_t nb = r.count(16);
  for (size_t i = 0; i < nb; ++i) {
    const int64_t id = r.get<int64_t>();
    if (id < 0 || static_cast<size_t>(id) >= nk) r.fail("a BoW vector of a keyframe that is not there");
    if (!m.database.empty() && id <= m.database.back().first) r.fail("BoW vectors out of order");
    BowVector bow(r.count(8));
    for (size_t j = 0; j < bow.size(); ++j) {
      bow[j].first = static_cast<WordId>(r.get<uint32_t>());
      bow[j].second = r.finiteF();
      if (j > 0 && bow[j].first <= bow[j - 1].first) r.fail("BoW words out of order");
      if (!(bow[j].second >= 0.f && bow[j].second <= 1.f)) r.fail("a BoW weight outside [0, 1]");
    }
    m.database.emplace_back(id, std::move(bow));
  }
  const size_t nl = r.count(8);
  for (size_t i = 0; i < nl; ++i) {
    const int a = r.get<int32_t>(), b = r.get<int32_t>();
    if (a < 0 || b < 0 || static_cast<size_t>(a) >= nk || static_cast<size_t>(b) >= nk) r.fail("a loop edge between keyframes that are not there");
    m.loops.emplace_back(a, b);
  }
  if (!r.done()) r.fail("bytes after the end");
  return m;
}

void writeMapFile(const std::string& path, const System& system) {
  const Vocabulary* vocab = system.vocabulary();
  writeMapFile(path, system.map(), system.camera(), vocab ? &system.database() : nullptr, vocab ? vocabularyFingerprint(*vocab) : 0,
               system.acceptedLoops());
}

void loadMapDatabase(const MapFile& map, const Vocabulary& vocabulary, KeyframeDatabase& database, const std::string& source) {
  if (map.database.empty()) return;
  if (map.vocabulary_fingerprint != vocabularyFingerprint(vocabulary))
    throw InputError(source, "the map's place database was made with another vocabulary");
  for (const auto& [id, bow] : map.database)
    for (const auto& [word, weight] : bow)
      if (word >= vocabulary.numWords())
        throw InputError(source, "a BoW word (" + std::to_string(word) + ") beyond the vocabulary's " + std::to_string(vocabulary.numWords()));
  database.clear();
  for (const auto& [id, bow] : map.database) database.add(id, bow);
}

}  // namespace dsmloop
