#include "dsmloop/view/scene.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "dsmloop/eval/eval.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/util/error.h"

namespace dsmloop::view {

namespace fs = std::filesystem;

namespace {

std::vector<std::string> splitWords(const std::string& line) {
  std::vector<std::string> w;
  std::istringstream in(line);
  for (std::string s; in >> s;) w.push_back(s);
  return w;
}

std::vector<std::string> splitCommas(const std::string& line) {
  std::vector<std::string> f;
  size_t start = 0;
  while (true) {
    const size_t c = line.find(',', start);
    std::string s = line.substr(start, c == std::string::npos ? std::string::npos : c - start);
    while (!s.empty() && (s.back() == '\r' || s.back() == ' ')) s.pop_back();
    while (!s.empty() && s.front() == ' ') s.erase(s.begin());
    f.push_back(s);
    if (c == std::string::npos) return f;
    start = c + 1;
  }
}

bool parseInt64(const std::string& s, int64_t& v) {
  const char* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, v);
  return ec == std::errc() && p == end;
}

/// Index of each keyframe timestamp.
std::map<int64_t, int> indexByTime(const Trajectory& t) {
  std::map<int64_t, int> m;
  for (size_t i = 0; i < t.size(); ++i) m.emplace(t.t_ns[i], static_cast<int>(i));
  return m;
}

}  // namespace

void readPlyPoints(const std::string& path, std::vector<Eigen::Vector3f>& points, std::vector<uint8_t>& grey) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open the file");
  std::string line;
  if (!std::getline(in, line) || line.rfind("ply", 0) != 0) throw InputError(path, "not a PLY file (no 'ply' line)");
  size_t n = 0;
  bool vertex = false, ascii = false;
  std::vector<std::string> props;  // of the vertex element, in order
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    const auto w = splitWords(line);
    if (w.empty() || w[0] == "comment" || w[0] == "obj_info") continue;
    if (w[0] == "end_header") break;
    if (w[0] == "format") {
      if (w.size() < 2 || w[1] != "ascii")
        throw InputError(path, "line " + std::to_string(line_no) + ": only ASCII PLY is read (as dsmloop run writes map.ply)");
      ascii = true;
    } else if (w[0] == "element") {
      if (w.size() != 3) throw InputError(path, "line " + std::to_string(line_no) + ": bad element line");
      vertex = w[1] == "vertex";
      if (vertex) {
        int64_t v = 0;
        if (!parseInt64(w[2], v) || v < 0 || v > 500000000)
          throw InputError(path, "line " + std::to_string(line_no) + ": bad vertex count '" + w[2] + "'");
        n = static_cast<size_t>(v);
      } else if (w[2] != "0") {
        throw InputError(path, "line " + std::to_string(line_no) + ": element '" + w[1] + "' before or besides the vertices is not read");
      }
    } else if (w[0] == "property") {
      if (vertex) {
        if (w.size() != 3 || w[1] == "list")
          throw InputError(path, "line " + std::to_string(line_no) + ": only scalar vertex properties are read");
        props.push_back(w[2]);
      }
    } else {
      throw InputError(path, "line " + std::to_string(line_no) + ": unknown header line '" + w[0] + "'");
    }
  }
  if (line != "end_header" && line.rfind("end_header", 0) != 0) throw InputError(path, "no end_header line");
  if (!ascii) throw InputError(path, "no format line");
  auto col = [&](const char* name) {
    const auto it = std::find(props.begin(), props.end(), name);
    return it == props.end() ? -1 : static_cast<int>(it - props.begin());
  };
  const int cx = col("x"), cy = col("y"), cz = col("z"), cr = col("red"), cg = col("green"), cb = col("blue");
  if (cx < 0 || cy < 0 || cz < 0) throw InputError(path, "the vertices have no x, y, z properties");
  points.clear(), grey.clear();
  points.reserve(n), grey.reserve(n);
  std::vector<double> v(props.size());
  for (size_t i = 0; i < n; ++i) {
    ++line_no;
    if (!std::getline(in, line)) throw InputError(path, "truncated: " + std::to_string(i) + " of " + std::to_string(n) + " vertices");
    std::istringstream ls(line);
    for (double& x : v)
      if (!(ls >> x)) throw InputError(path, "line " + std::to_string(line_no) + ": expected " + std::to_string(props.size()) + " numbers");
    const Eigen::Vector3f p(static_cast<float>(v[cx]), static_cast<float>(v[cy]), static_cast<float>(v[cz]));
    if (!p.allFinite()) throw InputError(path, "line " + std::to_string(line_no) + ": a coordinate that is not finite");
    double g = 160;
    if (cr >= 0 && cg >= 0 && cb >= 0) g = (v[cr] + v[cg] + v[cb]) / 3.0;
    points.push_back(p);
    grey.push_back(static_cast<uint8_t>(std::clamp(std::lround(g), 0L, 255L)));
  }
}

std::vector<std::pair<int64_t, int64_t>> readAcceptedLoops(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open the file");
  std::string line;
  if (!std::getline(in, line)) return {};
  const auto head = splitCommas(line);
  auto col = [&](const char* name) {
    const auto it = std::find(head.begin(), head.end(), name);
    if (it == head.end()) throw InputError(path, std::string("no '") + name + "' column in the header");
    return static_cast<size_t>(it - head.begin());
  };
  const size_t cq = col("query_t_ns"), cm = col("match_t_ns"), ca = col("accepted");
  std::vector<std::pair<int64_t, int64_t>> loops;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    const auto f = splitCommas(line);
    int64_t q = 0, m = 0;
    if (f.size() <= std::max({cq, cm, ca}) || !parseInt64(f[cq], q) || !parseInt64(f[cm], m))
      throw InputError(path, "line " + std::to_string(line_no) + ": bad row");
    if (f[ca] == "1") loops.emplace_back(q, m);
  }
  return loops;
}

Trajectory alignGroundTruthTo(const Trajectory& gt, const Trajectory& est) {
  const Association a = associate(gt, est, 0.01, 0.0);
  if (a.ref_idx.size() < 3) throw InputError("fewer than 3 poses of the ground truth match the trajectory's timestamps");
  Trajectory g = select(gt, a.ref_idx);
  const Trajectory e = select(est, a.est_idx);
  EvalOptions o;
  o.align = true;
  o.correct_scale = true;
  const Alignment al = alignTrajectory(g, e, o);  // S maps the ground truth into the estimate's frame
  const Sim3& S = al.S_ref_est;
  Trajectory out;
  for (size_t i = 0; i < gt.size(); ++i) {
    const SE3& T = gt.T_world_cam[i];
    out.push_back(gt.t_ns[i], SE3(S.quat() * T.quat(), S * T.translation()));
  }
  return out;
}

ViewScene loadViewScene(const std::string& out_dir, const ViewLoadOptions& options) {
  if (!fs::is_directory(out_dir)) throw InputError(out_dir, "not a folder (give the output folder of dsmloop run)");
  const fs::path dir(out_dir);
  const std::string kf_path = (dir / "keyframes.txt").string();
  if (!fs::exists(kf_path)) throw InputError(out_dir, "no keyframes.txt: not the output folder of dsmloop run");
  ViewScene s;
  s.title = out_dir;
  if (fs::file_size(kf_path) > 0) s.keyframes = readTrajectory(kf_path, TrajectoryFormat::Tum);
  const fs::path traj_path = dir / "trajectory.txt";
  if (fs::exists(traj_path) && fs::file_size(traj_path) > 0) s.trajectory = readTrajectory(traj_path.string(), TrajectoryFormat::Tum);
  if (fs::exists(dir / "map.ply")) readPlyPoints((dir / "map.ply").string(), s.points, s.grey);
  thinPoints(s, options.max_points);
  const auto by_time = indexByTime(s.keyframes);
  if (fs::exists(dir / "loops.csv")) {
    size_t unknown = 0;
    for (const auto& [q, m] : readAcceptedLoops((dir / "loops.csv").string())) {
      const auto iq = by_time.find(q), im = by_time.find(m);
      if (iq == by_time.end() || im == by_time.end()) {
        ++unknown;
        continue;
      }
      s.loops.emplace_back(iq->second, im->second);
    }
    if (unknown) spdlog::warn("view: {} accepted loops of loops.csv name keyframes that keyframes.txt does not have", unknown);
  }
  std::string dataset;
  int camera = options.camera;
  const fs::path run_json = dir / "run.json";
  if (fs::exists(run_json)) {
    nlohmann::json j;
    try {
      std::ifstream in(run_json);
      j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
      throw InputError(run_json.string(), std::string("not valid JSON: ") + e.what());
    }
    if (j.contains("dataset") && j["dataset"].is_string()) {
      dataset = j["dataset"].get<std::string>();
      s.title = dataset;
      // The path as given to `dsmloop run` is relative to where it ran; the absolute one is tried first.
      if (j.contains("dataset_absolute") && j["dataset_absolute"].is_string() &&
          fs::exists(j["dataset_absolute"].get<std::string>()))
        dataset = j["dataset_absolute"].get<std::string>();
    }
    if (camera < 0 && j.contains("config") && j["config"].contains("dataset") && j["config"]["dataset"].contains("camera") &&
        j["config"]["dataset"]["camera"].is_number_integer())
      camera = j["config"]["dataset"]["camera"].get<int>();
    if (j.contains("camera") && j["camera"].contains("refined")) {
      const auto& c = j["camera"]["refined"];
      auto num = [&](const char* k, double d) { return c.contains(k) && c[k].is_number() ? c[k].get<double>() : d; };
      s.camera.fx = num("fx", 0), s.camera.fy = num("fy", 0), s.camera.cx = num("cx", 0), s.camera.cy = num("cy", 0);
      s.camera.width = static_cast<int>(num("width", 0)), s.camera.height = static_cast<int>(num("height", 0));
    }
    auto indices = [&](const char* key, std::vector<int>& out) {
      if (j.contains(key) && j[key].is_array())
        for (const auto& t : j[key])
          if (t.is_number_integer())
            if (auto it = by_time.find(t.get<int64_t>()); it != by_time.end()) out.push_back(it->second);
    };
    indices("window_t_ns", s.window);
    indices("covisible_t_ns", s.covisible);
  }
  // Ground truth: as given, else the dataset's when its folder is there.
  std::string gt_source = options.ground_truth;
  if (gt_source.empty() && !dataset.empty() && fs::exists(dataset)) gt_source = dataset;
  if (gt_source.empty()) {
    s.ground_truth_note = dataset.empty() ? "no ground truth (no run.json; give --gt)"
                                          : "no ground truth (the dataset " + dataset + " is not there; give --gt)";
  } else if (s.trajectory.size() < 3) {
    s.ground_truth_note = "no ground truth shown: the trajectory has fewer than 3 poses";
  } else {
    Trajectory gt;
    bool have = true;
    try {
      gt = fs::is_directory(gt_source) ? readDatasetGroundTruth(gt_source, std::max(camera, 0)) : readTrajectory(gt_source);
    } catch (const InputError& e) {
      if (!options.ground_truth.empty()) throw;  // asked for: an error
      s.ground_truth_note = std::string("no ground truth: ") + e.what();
      have = false;
    }
    if (have) {
      try {
        s.ground_truth = alignGroundTruthTo(gt, s.trajectory);
        s.ground_truth_note = "ground truth of " + gt_source + ", Sim(3)-aligned to the trajectory";
      } catch (const InputError& e) {
        if (!options.ground_truth.empty()) throw InputError(gt_source, e.what());
        s.ground_truth_note = std::string("no ground truth: ") + e.what();
      }
    }
  }
  return s;
}

void appendKeyframePoints(const Keyframe& k, const PinholeCamera& cam, ViewScene& s) {
  for (const MapPoint& p : k.points) {
    s.points.push_back((k.T_world_cam * (cam.unproject(Vec2(p.u, p.v)) / p.idepth)).cast<float>());
    s.grey.push_back(static_cast<uint8_t>(std::clamp(static_cast<int>(p.intensity[4]), 0, 255)));
  }
}

void thinPoints(ViewScene& s, size_t max_points) {
  if (max_points == 0 || s.points.size() <= max_points) return;
  const double step = static_cast<double>(s.points.size()) / static_cast<double>(max_points);
  std::vector<Eigen::Vector3f> p;
  std::vector<uint8_t> g;
  for (size_t i = 0; i < max_points; ++i) {
    const size_t k = static_cast<size_t>(i * step);
    p.push_back(s.points[k]), g.push_back(s.grey[k]);
  }
  spdlog::info("view: {} of the {} map points shown (--max-points)", p.size(), s.points.size());
  s.points.swap(p), s.grey.swap(g);
}

ViewScene loadMapFileScene(const std::string& path, const ViewLoadOptions& options) {
  const MapFile m = readMapFile(path);
  ViewScene s;
  s.title = path + " (map file)";
  s.camera = m.camera;
  s.ground_truth_note = "a map file: no trajectory or ground truth in it";
  for (const auto& k : m.keyframes) {
    s.keyframes.push_back(k->t_ns, k->T_world_cam);
    appendKeyframePoints(*k, m.camera, s);
  }
  for (const auto& [a, b] : m.loops) s.loops.emplace_back(a, b);
  thinPoints(s, options.max_points);
  return s;
}

ViewScene loadSceneFrom(const std::string& path, const ViewLoadOptions& options) {
  if (fs::is_regular_file(path)) return loadMapFileScene(path, options);
  return loadViewScene(path, options);
}

std::string base64(const void* data, size_t bytes) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* b = static_cast<const uint8_t*>(data);
  std::string out;
  out.reserve((bytes + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes; i += 3) {
    const uint32_t v = (uint32_t(b[i]) << 16) | (uint32_t(b[i + 1]) << 8) | b[i + 2];
    out += k[v >> 18], out += k[(v >> 12) & 63], out += k[(v >> 6) & 63], out += k[v & 63];
  }
  if (i + 1 == bytes) {
    const uint32_t v = uint32_t(b[i]) << 16;
    out += k[v >> 18], out += k[(v >> 12) & 63], out += "==";
  } else if (i + 2 == bytes) {
    const uint32_t v = (uint32_t(b[i]) << 16) | (uint32_t(b[i + 1]) << 8);
    out += k[v >> 18], out += k[(v >> 12) & 63], out += k[(v >> 6) & 63], out += '=';
  }
  return out;
}

namespace {

/// float32 little-endian (this machine's order: x86-64 and AArch64 Linux are little-endian).
std::string floats(const std::vector<float>& v) { return base64(v.data(), v.size() * sizeof(float)); }

std::string positions(const Trajectory& t) {
  std::vector<float> v;
  v.reserve(t.size() * 3);
  for (const SE3& T : t.T_world_cam)
    for (int k = 0; k < 3; ++k) v.push_back(static_cast<float>(T.translation()[k]));
  return floats(v);
}

std::string poses(const Trajectory& t) {
  std::vector<float> v;
  v.reserve(t.size() * 7);
  for (const SE3& T : t.T_world_cam) {
    const auto& p = T.translation();
    const Quat& q = T.quat();
    for (double x : {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()}) v.push_back(static_cast<float>(x));
  }
  return floats(v);
}

}  // namespace

nlohmann::json sceneToJson(const ViewScene& s) {
  static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float));
  nlohmann::json j;
  j["format"] = "dsmloop-view";
  j["version"] = 1;
  j["title"] = s.title;
  j["finished"] = s.finished;
  j["frame_index"] = s.frame_index;
  j["camera"] = {{"width", s.camera.width}, {"height", s.camera.height}, {"fx", s.camera.fx},
                 {"fy", s.camera.fy}, {"cx", s.camera.cx}, {"cy", s.camera.cy}};
  j["points"] = {{"count", s.points.size()},
                 {"xyz", base64(s.points.data(), s.points.size() * sizeof(Eigen::Vector3f))},
                 {"grey", base64(s.grey.data(), s.grey.size())}};
  j["keyframes"] = {{"count", s.keyframes.size()}, {"pose", poses(s.keyframes)}};
  j["trajectory"] = {{"count", s.trajectory.size()}, {"xyz", positions(s.trajectory)}};
  j["ground_truth"] = {{"count", s.ground_truth.size()}, {"xyz", positions(s.ground_truth)}, {"note", s.ground_truth_note}};
  nlohmann::json loops = nlohmann::json::array();
  for (const auto& [a, b] : s.loops) loops.push_back({a, b});
  j["loops"] = loops;
  j["window"] = s.window;
  j["covisible"] = s.covisible;
  j["tracked"] = {{"count", s.tracked.size()}, {"xyz", base64(s.tracked.data(), s.tracked.size() * sizeof(Eigen::Vector3f))}};
  if (s.current) {
    Trajectory c;
    c.push_back(0, *s.current);
    j["current"] = poses(c);
  } else {
    j["current"] = nullptr;
  }
  return j;
}

}  // namespace dsmloop::view
