// Reading camera calibrations: EuRoC/Kalibr-style YAML and DSO / TUM monoVO camera.txt.
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "dsmloop/io/camera.h"
#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {
std::string readTextFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open file");
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) throw InputError(path, "cannot read file");
  return ss.str();
}

double toDouble(const YAML::Node& n, const std::string& source, const std::string& key) {
  if (!n.IsScalar()) throw InputError(source, "'" + key + "' must be a number");
  const std::string s = n.Scalar();
  double v = 0;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throw InputError(source, "'" + key + "' is not a number ('" + s + "')");
  }
  if (!std::isfinite(v)) throw InputError(source, "'" + key + "' is not finite ('" + s + "')");
  return v;
}

std::string toText(const YAML::Node& n, const std::string& source, const std::string& key) {
  if (!n.IsScalar()) throw InputError(source, "'" + key + "' must be a name");
  return n.Scalar();
}

std::vector<double> toVector(const YAML::Node& n, const std::string& source, const std::string& key) {
  if (!n.IsSequence()) throw InputError(source, "'" + key + "' must be a list of numbers");
  std::vector<double> out;
  for (size_t i = 0; i < n.size(); ++i) out.push_back(toDouble(n[i], source, key + "[" + std::to_string(i) + "]"));
  return out;
}

/// An image side read as a number: whole and within CameraCalibration::kMaxSide, so that the cast
/// to int is defined (it is not for NaN or beyond int's range); the sign is left to check().
bool wholeSide(double v) { return v == std::floor(v) && std::abs(v) <= CameraCalibration::kMaxSide; }

std::vector<double> matrixData(const YAML::Node& n, const std::string& source, const std::string& key) {
  // Either {rows, cols, data: [...]} (EuRoC / OpenCV) or a flat list or a list of rows.
  std::vector<double> data;
  if (n.IsMap()) {
    if (!n["data"]) throw InputError(source, "'" + key + "' has no 'data'");
    data = toVector(n["data"], source, key + ".data");
    if (n["rows"] && n["cols"]) {
      const double r = toDouble(n["rows"], source, key + ".rows"), c = toDouble(n["cols"], source, key + ".cols");
      if (r * c != static_cast<double>(data.size()))
        throw InputError(source, "'" + key + "': rows*cols does not match the data size");
    }
  } else if (n.IsSequence() && n.size() > 0 && n[0].IsSequence()) {
    for (size_t i = 0; i < n.size(); ++i) {
      const auto row = toVector(n[i], source, key);
      data.insert(data.end(), row.begin(), row.end());
    }
  } else {
    data = toVector(n, source, key);
  }
  return data;
}
}  // namespace

CameraCalibration parseCalibrationYaml(const std::string& text_in, const std::string& source) {
  // OpenCV writes a "%YAML:1.0" directive that yaml-cpp rejects: drop any such directive line.
  std::string text;
  {
    std::istringstream is(text_in);
    std::string line;
    while (std::getline(is, line)) {
      if (line.rfind("%YAML", 0) == 0) continue;
      if (line.rfind("---", 0) == 0 && text.find_first_not_of(" \t\r\n") == std::string::npos) continue;
      text += line;
      text += '\n';
    }
  }
  YAML::Node doc;
  try {
    doc = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(source, "invalid YAML: " + std::string(e.what()));
  }
  if (!doc.IsMap()) throw InputError(source, "expected a YAML mapping with camera calibration keys");

  // Kalibr camchain: the calibration of cam0 sits under "cam0".
  const bool kalibr = !doc["intrinsics"] && !doc["camera_matrix"] && doc["cam0"] && doc["cam0"].IsMap();
  const YAML::Node root = kalibr ? doc["cam0"] : doc;

  CameraCalibration c;
  c.source = source;
  if (root["camera_matrix"]) {
    // ROS camera_info / OpenCV style: image_width, image_height, camera_matrix (3x3).
    if (!root["image_width"] || !root["image_height"])
      throw InputError(source, "missing key 'image_width' or 'image_height' (next to camera_matrix)");
    const double w = toDouble(root["image_width"], source, "image_width");
    const double h = toDouble(root["image_height"], source, "image_height");
    if (!wholeSide(w) || !wholeSide(h))
      throw InputError(source, "image size must be whole numbers of at most " +
                                   std::to_string(CameraCalibration::kMaxSide) + " pixels");
    c.width = static_cast<int>(w);
    c.height = static_cast<int>(h);
    const auto K = matrixData(root["camera_matrix"], source, "camera_matrix");
    if (K.size() != 9) throw InputError(source, "'camera_matrix' must be 3x3");
    c.fx = K[0], c.fy = K[4], c.cx = K[2], c.cy = K[5];
  } else {
    if (!root["resolution"]) throw InputError(source, "missing key 'resolution' ([width, height])");
    if (!root["intrinsics"]) throw InputError(source, "missing key 'intrinsics' ([fx, fy, cx, cy])");
    const auto res = toVector(root["resolution"], source, "resolution");
    if (res.size() != 2) throw InputError(source, "'resolution' must have 2 values (width, height)");
    if (!wholeSide(res[0]) || !wholeSide(res[1]))
      throw InputError(source, "'resolution' must be whole numbers of at most " +
                                   std::to_string(CameraCalibration::kMaxSide) + " pixels");
    c.width = static_cast<int>(res[0]);
    c.height = static_cast<int>(res[1]);
    const auto k = toVector(root["intrinsics"], source, "intrinsics");
    if (k.size() != 4)
      throw InputError(source, "'intrinsics' must have 4 values (fx, fy, cx, cy), got " + std::to_string(k.size()));
    c.fx = k[0], c.fy = k[1], c.cx = k[2], c.cy = k[3];
  }

  std::string camera_model = "pinhole";
  if (root["camera_model"]) camera_model = toText(root["camera_model"], source, "camera_model");
  for (const char* key : {"distortion_coefficients", "distortion_coeffs"}) {
    if (!root[key]) continue;
    const YAML::Node& d = root[key];
    c.distortion = d.IsMap() ? matrixData(d, source, key) : toVector(d, source, key);
    break;
  }
  const bool has_model = static_cast<bool>(root["distortion_model"]);
  const std::string distortion_model = has_model ? toText(root["distortion_model"], source, "distortion_model") : "";
  try {
    if (has_model) {
      c.model = parseDistortionModel(distortion_model);
    } else if (camera_model == "fisheye" || camera_model == "equidistant") {
      c.model = DistortionModel::Equidistant;
    } else if (camera_model == "fov" || camera_model == "atan") {
      c.model = DistortionModel::Fov;
    } else if (camera_model == "pinhole") {
      c.model = c.distortion.empty() ? DistortionModel::None : DistortionModel::RadTan;
    } else {
      throw InputError("unknown camera_model '" + camera_model + "' (expected pinhole, fisheye or fov)");
    }
  } catch (const InputError& e) {
    throw InputError(source, e.what());
  }
  if (camera_model != "pinhole" && camera_model != "fisheye" && camera_model != "equidistant" &&
      camera_model != "fov" && camera_model != "atan")
    throw InputError(source, "unknown camera_model '" + camera_model + "' (expected pinhole, fisheye or fov)");

  if (root["T_BS"]) {
    const auto t = matrixData(root["T_BS"], source, "T_BS");
    if (t.size() != 16 && t.size() != 12) throw InputError(source, "'T_BS' must be a 4x4 (or 3x4) matrix");
    Mat4 T = Mat4::Identity();
    for (int r = 0; r < static_cast<int>(t.size()) / 4; ++r)
      for (int col = 0; col < 4; ++col) T(r, col) = t[r * 4 + col];
    const Mat3 R = T.block<3, 3>(0, 0);
    if ((R.transpose() * R - Mat3::Identity()).norm() > 1e-3 || R.determinant() < 0)
      throw InputError(source, "'T_BS' rotation is not a rotation matrix");
    c.T_body_cam = SE3(T);
  }
  if (!root["T_BS"] && root["T_cam_imu"]) {  // Kalibr: IMU in the camera frame -> camera in the body
    const auto t = matrixData(root["T_cam_imu"], source, "T_cam_imu");
    if (t.size() != 16) throw InputError(source, "'T_cam_imu' must be a 4x4 matrix");
    Mat4 T;
    for (int r = 0; r < 4; ++r)
      for (int col = 0; col < 4; ++col) T(r, col) = t[r * 4 + col];
    const Mat3 R = T.block<3, 3>(0, 0);
    if ((R.transpose() * R - Mat3::Identity()).norm() > 1e-3 || R.determinant() < 0)
      throw InputError(source, "'T_cam_imu' rotation is not a rotation matrix");
    c.T_body_cam = SE3(T).inverse();
  }
  if (root["rate_hz"]) c.rate_hz = toDouble(root["rate_hz"], source, "rate_hz");
  c.check();
  return c;
}

CameraCalibration readCalibrationYaml(const std::string& path) {
  return parseCalibrationYaml(readTextFile(path), path);
}

// ---------------------------------------------------------------------------------------------
// DSO camera.txt

namespace {
bool parseNumbers(const std::string& s, std::vector<double>& out) {
  std::istringstream is(s);
  out.clear();
  std::string tok;
  while (is >> tok) {
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0') return false;
    out.push_back(v);
  }
  return true;
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}
}  // namespace

DsoCameraFile readDsoCameraTxt(const std::string& path) { return parseDsoCameraTxt(readTextFile(path), path); }

DsoCameraFile parseDsoCameraTxt(const std::string& text, const std::string& path) {
  std::istringstream is(text);
  std::string l1, l2, l3, l4;
  std::getline(is, l1);
  std::getline(is, l2);
  std::getline(is, l3);
  std::getline(is, l4);
  l1 = trim(l1), l2 = trim(l2), l3 = trim(l3), l4 = trim(l4);
  if (l1.empty()) throw InputError(path, "empty camera file");

  DsoCameraFile f;
  CameraCalibration& c = f.calib;
  c.source = path;
  std::string prefix;
  std::string rest = l1;
  if (!l1.empty() && std::isalpha(static_cast<unsigned char>(l1[0]))) {
    const auto sp = l1.find_first_of(" \t");
    prefix = l1.substr(0, sp);
    rest = sp == std::string::npos ? "" : l1.substr(sp + 1);
  }
  std::vector<double> p;
  if (!parseNumbers(rest, p)) throw InputError(path, "line 1: expected numbers: '" + l1 + "'");
  auto need = [&](size_t n) {
    if (p.size() != n)
      throw InputError(path, "line 1: " + (prefix.empty() ? std::string("model") : prefix) + " needs " +
                                 std::to_string(n) + " numbers, got " + std::to_string(p.size()));
  };
  if (prefix.empty()) {
    if (p.size() == 8) {
      c.model = DistortionModel::RadTan;
    } else if (p.size() == 5) {
      c.model = p[4] == 0 ? DistortionModel::None : DistortionModel::Fov;
    } else {
      throw InputError(path, "line 1: expected 5 (FOV/pinhole) or 8 (RadTan) numbers, got " + std::to_string(p.size()));
    }
  } else if (prefix == "FOV") {
    need(5);
    c.model = DistortionModel::Fov;
  } else if (prefix == "Pinhole") {
    need(5);
    c.model = DistortionModel::None;
  } else if (prefix == "RadTan" || prefix == "OpenCV") {
    need(8);
    c.model = DistortionModel::RadTan;
  } else if (prefix == "EquiDistant" || prefix == "KannalaBrandt") {
    need(8);
    c.model = DistortionModel::Equidistant;
  } else {
    throw InputError(path, "line 1: unknown camera model '" + prefix + "'");
  }
  std::vector<double> wh;
  if (!parseNumbers(l2, wh) || wh.size() != 2) throw InputError(path, "line 2: expected 'width height'");
  if (!wholeSide(wh[0]) || !wholeSide(wh[1]) || wh[0] <= 0 || wh[1] <= 0)
    throw InputError(path, "line 2: bad image size '" + l2 + "'");
  c.width = static_cast<int>(wh[0]);
  c.height = static_cast<int>(wh[1]);
  c.fx = p[0], c.fy = p[1], c.cx = p[2], c.cy = p[3];
  // DSO's relative format: intrinsics as fractions of the image size, pixel (0,0) covering
  // [0,1]^2 -> shift by -0.5 to our pixel-centre convention.
  if (c.cx < 1 && c.cy < 1) {
    c.fx *= c.width;
    c.fy *= c.height;
    c.cx = c.cx * c.width - 0.5;
    c.cy = c.cy * c.height - 0.5;
  }
  if (c.model == DistortionModel::Fov) c.distortion = {p[4]};
  if (c.model == DistortionModel::RadTan || c.model == DistortionModel::Equidistant)
    c.distortion = {p[4], p[5], p[6], p[7]};
  c.check();

  if (l3 == "crop" || l3.empty()) {
    f.undistort.alpha = 0;
  } else if (l3 == "full") {
    f.undistort.alpha = 1;
  } else if (l3 == "none") {
    f.undistort.alpha = 0;
  } else {
    std::vector<double> o;
    if (!parseNumbers(l3, o) || o.size() != 5) throw InputError(path, "line 3: expected crop, full, none or 5 numbers");
    // An explicit output K is approximated by the crop rectangle (documented).
    f.undistort.alpha = 0;
  }
  if (!l4.empty()) {
    std::vector<double> o;
    if (!parseNumbers(l4, o) || o.size() != 2 || !wholeSide(o[0]) || !wholeSide(o[1]) || o[0] <= 0 || o[1] <= 0)
      throw InputError(path, "line 4: expected 'out_width out_height'");
    f.undistort.out_width = static_cast<int>(o[0]);
    f.undistort.out_height = static_cast<int>(o[1]);
  }
  return f;
}

// ---------------------------------------------------------------------------------------------
// KITTI calib.txt

std::vector<double> parseKittiProjection(const std::string& text, const std::string& key, const std::string& source) {
  std::istringstream is(text);
  std::string line;
  for (size_t ln = 1; std::getline(is, line); ++ln) {
    std::istringstream ls(line);
    std::vector<std::string> cols;
    for (std::string t; ls >> t;) cols.push_back(t);
    if (cols.empty() || cols[0] != key + ":") continue;
    if (cols.size() != 13)
      throw InputError(source, "line " + std::to_string(ln) + ": " + key + " needs 12 numbers, got " +
                                   std::to_string(cols.size() - 1));
    std::vector<double> P;
    for (size_t i = 1; i < cols.size(); ++i) {
      char* end = nullptr;
      const double v = std::strtod(cols[i].c_str(), &end);
      if (end == cols[i].c_str() || *end != '\0' || !std::isfinite(v))
        throw InputError(source, "line " + std::to_string(ln) + ": not a number '" + cols[i] + "'");
      P.push_back(v);
    }
    return P;
  }
  throw InputError(source, "missing " + key + " (projection matrix of the camera)");
}

}  // namespace dsmloop
