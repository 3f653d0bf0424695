// Fuzz entry points (see fuzz_targets.h). Only InputError is an acceptable outcome of bad input;
// the checks marked "invariant" throw std::logic_error for results that a parser must never give.
#include "fuzz_targets.h"

#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <stdexcept>
#include <unordered_set>

#include "dsmloop/io/camera.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/io/zip_reader.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/system/runner.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options_io.h"

namespace dsmloop::fuzz {

namespace {

std::string asText(const uint8_t* data, size_t size) { return std::string(reinterpret_cast<const char*>(data), size); }

void invariant(bool ok, const std::string& what) {
  if (!ok) throw std::logic_error("fuzz invariant violated: " + what);
}

// Output sizes of the undistortion maps are capped so that one execution stays in milliseconds:
// the maps cost O(output pixels) per construction (the 400 border samples of the input do not
// depend on the size).
constexpr int kMaxOutW = 48, kMaxOutH = 32;

/// The undistorter of a camera and output, or null when it is refused (InputError). The maps cost
/// far more than parsing, and most mutations of a file leave its camera as it was: the undistorters
/// of the recent cameras are kept (by the exact numbers), so that the runs spend their time on new
/// inputs.
std::shared_ptr<const Undistorter> cachedUndistorter(const CameraCalibration& c, const UndistortOptions& o) {
  static std::map<std::string, std::shared_ptr<const Undistorter>> cache;
  std::string key;
  auto add = [&](const auto& v) { key.append(reinterpret_cast<const char*>(&v), sizeof v); };
  add(c.width), add(c.height), add(c.fx), add(c.fy), add(c.cx), add(c.cy), add(c.model);
  for (double d : c.distortion) add(d);
  add(c.distortion.size()), add(o.out_width), add(o.out_height), add(o.alpha);
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  if (cache.size() >= 256) cache.clear();
  std::shared_ptr<const Undistorter> made;
  try {
    made = std::make_shared<const Undistorter>(c, o);
  } catch (const InputError&) {
  }
  cache.emplace(key, made);
  return made;
}

/// What the program does with a calibration that passed check(): the undistortion maps, a few
/// rays through the distortion model and back, and (for small inputs) one image undistorted.
void useCamera(const CameraCalibration& c, UndistortOptions o) {
  for (double fu : {0.0, 0.5, 1.0})
    for (double fv : {0.0, 0.5, 1.0}) {
      const Vec2 uv(fu * (c.width - 1), fv * (c.height - 1));
      const Vec3 ray = c.unprojectDistorted(uv);
      if (ray.allFinite() && ray.z() > 0) (void)c.projectDistorted(ray);
    }
  const int out_w = o.out_width > 0 ? o.out_width : c.width, out_h = o.out_height > 0 ? o.out_height : c.height;
  if (static_cast<int64_t>(out_w) * out_h > static_cast<int64_t>(kMaxOutW) * kMaxOutH) {
    o.out_width = std::min(out_w, kMaxOutW);
    o.out_height = std::min(out_h, kMaxOutH);
  }
  const std::shared_ptr<const Undistorter> made = cachedUndistorter(c, o);
  if (!made) return;
  const Undistorter& u = *made;
  const PinholeCamera& out = u.output();
  invariant(out.width > 0 && out.height > 0, "undistorted camera without pixels");
  invariant(u.isIdentity() || (std::isfinite(out.fx) && std::isfinite(out.fy) && out.fx > 0 && out.fy > 0),
            "undistorted camera with a bad focal length");
  if (static_cast<int64_t>(c.width) * c.height <= 256 * 256) {
    cv::Mat img(c.height, c.width, CV_8U);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) img.at<uint8_t>(y, x) = static_cast<uint8_t>(x * 7 + y * 3);
    const cv::Mat r = u.undistort(img);
    invariant(r.cols == out.width && r.rows == out.height && r.type() == CV_8U, "undistorted image of the wrong size");
  }
}

void checkTrajectory(const Trajectory& t) {
  invariant(!t.empty() && t.t_ns.size() == t.T_world_cam.size(), "trajectory with mismatched or no poses");
  for (size_t i = 0; i < t.size(); ++i) {
    const SE3& T = t.T_world_cam[i];
    invariant(T.isFinite(), "non-finite pose");
    invariant(std::abs(T.quat().norm() - 1.0) < 1e-9, "pose whose rotation is not a unit quaternion");
    if (i > 0 && !t.by_index) invariant(t.t_ns[i] >= t.t_ns[i - 1], "timestamps going back");
  }
}

int trajectory(const uint8_t* data, size_t size, TrajectoryFormat format) {
  const std::string text = asText(data, size);
  for (const TrajectoryFormat f : {format, TrajectoryFormat::Auto})
    for (const bool dup : {false, true}) {
      try {
        TrajectoryReadOptions o;
        o.allow_duplicate_timestamps = dup;
        checkTrajectory(parseTrajectory(text, "fuzz.txt", f, o));
      } catch (const InputError&) {
      }
    }
  return 0;
}

uint64_t mix(uint64_t x) {  // splitmix64
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

void useVocabulary(const Vocabulary& voc, size_t seed) {
  invariant(!voc.empty() && voc.numNodes() >= 2, "loaded an empty vocabulary");
  std::vector<OrbDescriptor> d(16);
  for (size_t i = 0; i < d.size(); ++i)
    for (size_t w = 0; w < 4; ++w) d[i][w] = mix(seed * 131 + i * 4 + w);
  d[1] = voc.nodes().back().descriptor;  // lands exactly on a leaf
  BowVector bow;
  FeatureVector fv;
  for (int depth : {1, 2, voc.L()}) voc.transform(d, bow, &fv, depth);
  for (const auto& [w, v] : bow) invariant(w < voc.numWords() && std::isfinite(v) && v >= 0, "bad BoW entry");
  const double s = Vocabulary::score(bow, bow);
  invariant(s >= 0 && s <= 1, "score outside [0, 1]");
}

/// A temporary file that the zip target rewrites for every input (ZipReader reads from a path).
class TempFile {
 public:
  TempFile() {
    std::error_code ec;
    std::filesystem::path dir = std::filesystem::temp_directory_path(ec);
    if (ec) dir = "/tmp";
    path_ = (dir / ("dsmloop_fuzz_" + std::to_string(::getpid()) + ".zip")).string();
  }
  ~TempFile() { std::remove(path_.c_str()); }
  const std::string& write(const uint8_t* data, size_t size) {
    std::ofstream f(path_, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    f.close();
    if (!f) throw std::runtime_error("fuzz: cannot write " + path_);
    return path_;
  }

 private:
  std::string path_;
};

}  // namespace

int calibYaml(const uint8_t* data, size_t size) {
  try {
    const CameraCalibration c = parseCalibrationYaml(asText(data, size), "fuzz.yaml");
    invariant(c.source == "fuzz.yaml", "calibration without its source");
    // The crop (alpha 0) or the full view (alpha 1), by the parity of the input's size: building
    // the undistorter is most of an execution (1600 rays of the border through the distortion's
    // inverse), and both share that part.
    UndistortOptions o;
    o.alpha = (size & 1) ? 1.0 : 0.0;
    useCamera(c, o);
  } catch (const InputError&) {
  }
  return 0;
}

int calibKitti(const uint8_t* data, size_t size) {
  const std::string text = asText(data, size);
  for (int camera : {0, 1}) {
    try {
      // As the KITTI reader builds the camera (src/io/dataset_kitti.cpp); the size comes from the images.
      const std::vector<double> P = parseKittiProjection(text, "P" + std::to_string(camera), "calib.txt");
      invariant(P.size() == 12, "projection matrix without 12 numbers");
      CameraCalibration c;
      c.fx = P[0], c.fy = P[5], c.cx = P[2], c.cy = P[6];
      c.model = DistortionModel::None;
      c.rate_hz = 10;
      c.source = "calib.txt";
      const double baseline = camera != 0 && P[0] > 0 ? -P[3] / P[0] : 0.0;
      c.T_body_cam = SE3(Quat::Identity(), Vec3(baseline, 0, 0));
      c.width = 124;
      c.height = 38;
      c.check();
      useCamera(c, {});
    } catch (const InputError&) {
    }
  }
  return 0;
}

int cameraTxt(const uint8_t* data, size_t size) {
  try {
    const DsoCameraFile f = parseDsoCameraTxt(asText(data, size), "camera.txt");
    useCamera(f.calib, f.undistort);
  } catch (const InputError&) {
  }
  return 0;
}

int trajTum(const uint8_t* data, size_t size) { return trajectory(data, size, TrajectoryFormat::Tum); }
int trajEuroc(const uint8_t* data, size_t size) { return trajectory(data, size, TrajectoryFormat::Euroc); }
int trajKitti(const uint8_t* data, size_t size) { return trajectory(data, size, TrajectoryFormat::Kitti); }

int vocabulary(const uint8_t* data, size_t size) {
  std::vector<char> b(reinterpret_cast<const char*>(data), reinterpret_cast<const char*>(data) + size);
  try {
    useVocabulary(Vocabulary::fromBytes(b, "fuzz.dsmvoc"), size);
  } catch (const InputError&) {
  }
  // The same bytes with a valid checksum: random bytes rarely pass it, and the structure checks
  // behind it are what a corrupt-but-checksummed (or hand-made) file meets.
  if (b.size() >= 16) {
    const uint64_t h = fnv1a64(b.data(), b.size() - 8);
    std::memcpy(b.data() + b.size() - 8, &h, 8);
    try {
      useVocabulary(Vocabulary::fromBytes(b, "fuzz.dsmvoc"), size);
    } catch (const InputError&) {
    }
  }
  return 0;
}

int zip(const uint8_t* data, size_t size) {
  static TempFile file;
  const std::string& path = file.write(data, size);
  try {
    const ZipReader z(path);
    size_t n = 0;
    for (const std::string& name : z.names()) {
      invariant(z.contains(name), "listed entry not found");
      if (++n > 64) break;
      try {
        (void)z.read(name);
      } catch (const InputError&) {
      }
    }
    try {
      (void)z.read("no such entry");
      invariant(z.contains("no such entry"), "read an entry that is not there");
    } catch (const InputError&) {
    }
  } catch (const InputError&) {
  }
  return 0;
}

int config(const uint8_t* data, size_t size) {
  RunConfig cfg;
  try {
    // As `dsmloop run --config` (loadOptionsFile) reads it.
    optionsFromJson(parseYaml(asText(data, size), "fuzz.yaml"), cfg);
  } catch (const InputError&) {
    return 0;
  }
  // What --print-config and config.yaml write must read back to the same options. Writing and
  // reading back the whole configuration (every option, ~10 KB of YAML) costs several times the
  // parse, and most accepted mutations give options already checked (a comment, a space, the same
  // number spelled otherwise): the round trip is a function of the options alone, so each distinct
  // set of options is checked once (by its written JSON's hash; a crash input replayed on its own
  // is always checked).
  const nlohmann::json j = optionsToJson(cfg);
  static std::unordered_set<size_t> checked;
  const size_t key = std::hash<std::string>{}(j.dump());
  if (checked.count(key)) return 0;
  if (checked.size() >= 4000000) checked.clear();
  std::string yaml;
  try {
    yaml = jsonToYaml(j);
  } catch (const nlohmann::json::exception& e) {
    invariant(false, std::string("accepted a configuration that cannot be written: ") + e.what());
  }
  RunConfig again;
  try {
    optionsFromJson(parseYaml(yaml, "config.yaml"), again);
  } catch (const InputError& e) {
    invariant(false, std::string("written configuration does not read back: ") + e.what() + "\n" + yaml);
  }
  invariant(optionsToJson(again) == j, "written configuration reads back different:\n" + yaml);
  checked.insert(key);
  return 0;
}

int image(const uint8_t* data, size_t size) {
  constexpr size_t kHeader = 9;
  if (size < kHeader) return 0;
  const uint8_t sel = data[0];
  auto s = [&](int i) { return static_cast<int8_t>(data[i]) / 127.0; };  // in [-1, 1]
  const std::vector<uint8_t> bytes(data + kHeader, data + size);
  try {
    // The dataset checks the decoded size against the calibration's; here the calibration is made
    // for the image (0 x 0: any size).
    const cv::Mat img = decodeGreyImage(bytes, "fuzz.img", 0, 0);
    const int w = img.cols, h = img.rows;
    invariant(img.type() == CV_8UC1 && w > 0 && h > 0,
              "decoded image of type " + std::to_string(img.type()) + " and size " + std::to_string(w) + "x" +
                  std::to_string(h) + ", expected 8-bit grey");
    if (static_cast<int64_t>(w) * h > 128 * 128) return 0;  // max_len bounds the bytes, not the pixels
    CameraCalibration c;
    c.width = w;
    c.height = h;
    c.fx = c.fy = 0.8 * std::max(w, h);
    c.cx = 0.5 * (w - 1);
    c.cy = 0.5 * (h - 1);
    c.source = "fuzz.yaml";
    switch (sel & 3) {
      case 0: c.model = DistortionModel::None; break;
      case 1:
        c.model = DistortionModel::RadTan;
        c.distortion = {0.5 * s(1), 0.3 * s(2), 0.01 * s(3), 0.01 * s(4)};
        if (sel & 4) c.distortion.push_back(0.1 * s(5));
        break;
      case 2:
        c.model = DistortionModel::Equidistant;
        c.distortion = {0.1 * s(1), 0.1 * s(2), 0.1 * s(3), 0.1 * s(4)};
        break;
      case 3:
        c.model = DistortionModel::Fov;
        c.distortion = {0.2 + 1.3 * data[1] / 255.0};
        break;
    }
    UndistortOptions o;
    o.alpha = (sel & 8) ? 1.0 : 0.0;
    switch ((sel >> 4) & 3) {
      case 0: break;
      case 1: o.out_width = std::max(1, w / 2), o.out_height = std::max(1, h / 2); break;
      case 2: o.out_width = std::min(2 * w, 128), o.out_height = std::min(2 * h, 128); break;
      case 3: o.out_width = 17, o.out_height = 13; break;
    }
    // Most mutations change only the image bytes: the undistorter of the header's camera is kept.
    const std::shared_ptr<const Undistorter> made = cachedUndistorter(c, o);
    if (!made) return 0;
    const Undistorter& u = *made;
    const cv::Mat out = u.undistort(img);
    invariant(out.cols == u.output().width && out.rows == u.output().height, "undistorted image of the wrong size");
    cv::Mat f;
    img.convertTo(f, CV_32F);
    const cv::Mat outf = u.undistort(f);
    invariant(outf.type() == CV_32F && outf.size() == out.size(), "undistorted float image of the wrong type or size");
  } catch (const InputError&) {
  }
  return 0;
}

const Vocabulary& fuzzVocabulary() {
  static const Vocabulary v = [] {
    std::vector<std::vector<OrbDescriptor>> images(3);
    uint64_t x = 0x9e3779b97f4a7c15ull;
    auto next = [&x] { return x = x * 6364136223846793005ull + 1442695040888963407ull; };
    for (auto& im : images)
      for (int i = 0; i < 30; ++i) im.push_back({next(), next(), next(), next()});
    VocabularyOptions o;
    o.k = 3, o.L = 2;
    return Vocabulary::train(images, o);
  }();
  return v;
}

int mapFile(const uint8_t* data, size_t size) {
  std::vector<char> b(reinterpret_cast<const char*>(data), reinterpret_cast<const char*>(data) + size);
  auto use = [](const std::vector<char>& bytes) {
    try {
      const MapFile m = parseMapFile(bytes, "fuzz.map");
      for (size_t i = 0; i < m.keyframes.size(); ++i) {
        const Keyframe& k = *m.keyframes[i];
        invariant(k.id == static_cast<int>(i), "keyframe id is not its index");
        for (const MapPoint& p : k.points) invariant(std::isfinite(p.idepth) && p.idepth > 0, "a point with a bad inverse depth");
        if (k.compact_image) {
          const cv::Mat im = k.imageOrDecoded();  // must not throw: checked at load
          invariant(im.cols == m.camera.width && im.rows == m.camera.height, "a keyframe image of another size");
        }
      }
      KeyframeDatabase db;
      try {
        loadMapDatabase(m, fuzzVocabulary(), db, "fuzz.map");
        invariant(db.size() == m.database.size(), "database entries lost");
        if (!m.database.empty()) (void)db.query(m.database.front().second);
      } catch (const InputError&) {
      }
    } catch (const InputError&) {
    }
  };
  use(b);
  constexpr size_t kHeader = 32;  // magic, version, pattern size, payload length, checksum
  if (b.size() >= kHeader) {
    const uint64_t len = b.size() - kHeader;
    std::memcpy(b.data() + 16, &len, 8);
    const uint64_t h = fnv1a64(b.data() + kHeader, len);
    std::memcpy(b.data() + 24, &h, 8);
    use(b);
  }
  return 0;
}

const std::vector<Target>& targets() {
  static const std::vector<Target> t = {
      {"calib_yaml", calibYaml, "calibration YAML (EuRoC sensor.yaml, Kalibr, ROS camera_info) + undistortion maps"},
      {"calib_kitti", calibKitti, "KITTI calib.txt (P0, P1) + calibration check"},
      {"camera_txt", cameraTxt, "DSO / TUM monoVO camera.txt + undistortion maps"},
      {"traj_tum", trajTum, "TUM trajectory text (as TUM and auto-detected)"},
      {"traj_euroc", trajEuroc, "EuRoC/ASL CSV trajectory (as EuRoC and auto-detected)"},
      {"traj_kitti", trajKitti, "KITTI poses text (as KITTI and auto-detected)"},
      {"vocab", vocabulary, "vocabulary file bytes (raw and re-checksummed) + transform"},
      {"zip", zip, "zip archive bytes (TUM monoVO images.zip) + every entry read"},
      {"config", config, "run configuration YAML + written config read back"},
      {"image", image, "camera header + encoded image bytes: decode + undistort"},
      {"map_file", mapFile, "map file bytes (raw and re-checksummed) + images + database"},
  };
  return t;
}

}  // namespace dsmloop::fuzz
