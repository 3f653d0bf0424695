// Trajectory files: TUM, EuRoC/ASL CSV and KITTI, read strictly (every problem names the file and
// the line) and written so that reading them back gives the same numbers.
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/atomic_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <Eigen/SVD>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

/// Splits on whitespace, or on commas (each field trimmed) when `commas` is set.
std::vector<std::string> splitFields(const std::string& line, bool commas) {
  std::vector<std::string> out;
  const auto space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  const size_t n = line.size();
  if (commas) {
    size_t b = 0;
    while (true) {
      const size_t e = std::min(line.find(',', b), n);
      size_t fb = b, fe = e;  // trimmed field
      while (fb < fe && space(line[fb])) ++fb;
      while (fe > fb && space(line[fe - 1])) --fe;
      out.emplace_back(line, fb, fe - fb);
      if (e == n) break;
      b = e + 1;
    }
  } else {
    size_t i = 0;
    while (i < n) {
      while (i < n && space(line[i])) ++i;
      const size_t b = i;
      while (i < n && !space(line[i])) ++i;
      if (i > b) out.emplace_back(line, b, i - b);
    }
  }
  return out;
}

bool isCommentOrBlank(const std::string& line) {
  const std::string t = trim(line);
  return t.empty() || t[0] == '#' || t[0] == '%';
}

/// Parses a finite double; returns false for anything else (including trailing garbage).
bool parseDouble(const std::string& s, double& out) {
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;  // from_chars does not accept a leading '+'
  const auto r = std::from_chars(b, e, out);
  return r.ec == std::errc() && r.ptr == e && std::isfinite(out);
}

bool parseInt64(const std::string& s, int64_t& out) {
  if (s.empty()) return false;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (*b == '+') ++b;
  const auto r = std::from_chars(b, e, out);
  return r.ec == std::errc() && r.ptr == e;
}

std::string where(const std::string& path, size_t line_no) {
  return path + ":" + std::to_string(line_no);
}

Quat checkedQuat(double w, double x, double y, double z, const std::string& at) {
  double n = std::sqrt(w * w + x * x + y * y + z * z);
  if (std::isinf(n)) {  // the squares of finite values like 1e200 overflow: scale by the largest first
    const double m = std::max({std::abs(w), std::abs(x), std::abs(y), std::abs(z)});
    w /= m, x /= m, y /= m, z /= m;
    n = std::sqrt(w * w + x * x + y * y + z * z);
  }
  if (!(n > 1e-6)) throw InputError(at, "quaternion has zero norm and cannot be normalised");
  return Quat(w / n, x / n, y / n, z / n);
}

struct Lines {
  std::vector<std::pair<size_t, std::string>> data;  ///< (1-based line number, text)
};

Lines readDataLines(std::istream& in, const std::string& path) {
  Lines lines;
  std::string line;
  size_t no = 0;
  while (std::getline(in, line)) {
    ++no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (isCommentOrBlank(line)) continue;
    lines.data.emplace_back(no, line);
  }
  if (in.bad()) throw InputError(path, "read error");
  return lines;
}

Lines readDataLines(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path, "is a directory, not a trajectory file");
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open trajectory file");
  return readDataLines(in, path);
}

void checkIncreasing(const Trajectory& traj, const std::string& at, bool allow_duplicates) {
  const size_t n = traj.t_ns.size();
  if (n < 2) return;
  const int64_t prev = traj.t_ns[n - 2], cur = traj.t_ns[n - 1];
  if (cur < prev) throw InputError(at, "timestamps must strictly increase (this one goes back in time)");
  if (cur == prev && !allow_duplicates)
    throw InputError(at, "timestamps must strictly increase (this one repeats the previous line's)");
}

Trajectory readTum(const std::string& path, const Lines& lines, bool dup) {
  Trajectory traj;
  for (const auto& [no, text] : lines.data) {
    const std::string at = where(path, no);
    const auto f = splitFields(text, false);
    if (f.size() != 8)
      throw InputError(at, fmt::format("expected 8 columns (t tx ty tz qx qy qz qw), found {}", f.size()));
    int64_t t = 0;
    try {
      t = parseSecondsToNs(f[0]);
    } catch (const InputError& e) {
      throw InputError(at, e.what());
    }
    double v[7];
    for (int k = 0; k < 7; ++k)
      if (!parseDouble(f[k + 1], v[k])) throw InputError(at, "not a finite number: '" + f[k + 1] + "'");
    const Quat q = checkedQuat(v[6], v[3], v[4], v[5], at);
    traj.push_back(t, SE3(q, Vec3(v[0], v[1], v[2])));
    checkIncreasing(traj, at, dup);
  }
  return traj;
}

Trajectory readEuroc(const std::string& path, const Lines& lines, bool dup) {
  Trajectory traj;
  bool first = true;
  for (const auto& [no, text] : lines.data) {
    const std::string at = where(path, no);
    const auto f = splitFields(text, true);
    int64_t t = 0;
    const bool t_ok = !f.empty() && parseInt64(f[0], t);
    if (first && !t_ok && !f.empty() && !f[0].empty() &&
        !std::isdigit(static_cast<unsigned char>(f[0][0])) && f[0][0] != '-' && f[0][0] != '+') {
      first = false;  // a header line without the leading '#'
      continue;
    }
    first = false;
    if (f.size() < 8)
      throw InputError(at, fmt::format("expected at least 8 comma-separated columns "
                                       "(t[ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z), found {}",
                                       f.size()));
    if (!t_ok) throw InputError(at, "timestamp is not an integer number of nanoseconds: '" + f[0] + "'");
    double v[7];
    for (int k = 0; k < 7; ++k)
      if (!parseDouble(f[k + 1], v[k])) throw InputError(at, "not a finite number: '" + f[k + 1] + "'");
    const Quat q = checkedQuat(v[3], v[4], v[5], v[6], at);
    traj.push_back(t, SE3(q, Vec3(v[0], v[1], v[2])));
    checkIncreasing(traj, at, dup);
  }
  return traj;
}

Trajectory readKitti(const std::string& path, const Lines& lines) {
  Trajectory traj;
  traj.by_index = true;
  int64_t index = 0;
  for (const auto& [no, text] : lines.data) {
    const std::string at = where(path, no);
    const auto f = splitFields(text, false);
    if (f.size() != 12)
      throw InputError(at, fmt::format("expected 12 columns (row-major 3x4 matrix), found {}", f.size()));
    Eigen::Matrix<double, 3, 4> M;
    for (int k = 0; k < 12; ++k) {
      double v;
      if (!parseDouble(f[k], v)) throw InputError(at, "not a finite number: '" + f[k] + "'");
      M(k / 4, k % 4) = v;
    }
    const Mat3 R = M.leftCols<3>();
    // KITTI files are often written with 6-9 significant digits; accept that much rounding.
    const double orth = (R.transpose() * R - Mat3::Identity()).norm();
    if (!(orth < 1e-2) || !(R.determinant() > 0.0))
      throw InputError(at, fmt::format("the 3x3 part is not a rotation matrix (|R^T R - I| = {:.3g}, "
                                       "det = {:.3g})", orth, R.determinant()));
    // Nearest rotation (polar decomposition via SVD), then a unit quaternion.
    Eigen::JacobiSVD<Mat3> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Mat3 Rn = svd.matrixU() * svd.matrixV().transpose();
    traj.push_back(index++, SE3(Rn, Vec3(M.col(3))));
  }
  return traj;
}

std::string formatDouble(double v) { return fmt::format("{}", v); }  // shortest round-trip form

std::string formatSeconds(int64_t t_ns) {
  const bool neg = t_ns < 0;
  // Work on the magnitude in unsigned arithmetic so INT64_MIN does not overflow.
  const uint64_t mag = neg ? static_cast<uint64_t>(-(t_ns + 1)) + 1u : static_cast<uint64_t>(t_ns);
  return fmt::format("{}{}.{:09d}", neg ? "-" : "", mag / 1000000000u, mag % 1000000000u);
}

}  // namespace

TrajectoryFormat parseTrajectoryFormat(const std::string& name) {
  const std::string n = lower(name);
  if (n == "auto") return TrajectoryFormat::Auto;
  if (n == "tum") return TrajectoryFormat::Tum;
  if (n == "euroc" || n == "asl") return TrajectoryFormat::Euroc;
  if (n == "kitti") return TrajectoryFormat::Kitti;
  throw InputError("trajectory format '" + name + "': expected tum, euroc, kitti or auto");
}

std::string toString(TrajectoryFormat f) {
  switch (f) {
    case TrajectoryFormat::Auto: return "auto";
    case TrajectoryFormat::Tum: return "tum";
    case TrajectoryFormat::Euroc: return "euroc";
    case TrajectoryFormat::Kitti: return "kitti";
  }
  return "auto";
}

namespace {
TrajectoryFormat detectFromLines(const std::string& path, const Lines& lines) {
  if (lines.data.empty()) throw InputError(path, "trajectory file has no poses");
  const auto& [no, text] = lines.data.front();
  if (text.find(',') != std::string::npos) return TrajectoryFormat::Euroc;
  const auto f = splitFields(text, false);
  if (f.size() == 12) return TrajectoryFormat::Kitti;
  if (f.size() == 8) return TrajectoryFormat::Tum;
  throw InputError(where(path, no),
                   fmt::format("cannot tell the trajectory format from {} whitespace-separated columns "
                               "(TUM has 8, KITTI 12, EuRoC is comma-separated)", f.size()));
}
}  // namespace

TrajectoryFormat detectTrajectoryFormat(const std::string& path) { return detectFromLines(path, readDataLines(path)); }

Trajectory readTrajectory(const std::string& path, TrajectoryFormat format) {
  return readTrajectory(path, format, TrajectoryReadOptions{});
}

namespace {
Trajectory parseLines(const Lines& lines, const std::string& path, TrajectoryFormat format,
                      const TrajectoryReadOptions& options) {
  const bool dup = options.allow_duplicate_timestamps;
  if (format == TrajectoryFormat::Auto) format = detectFromLines(path, lines);
  Trajectory traj;
  switch (format) {
    case TrajectoryFormat::Tum: traj = readTum(path, lines, dup); break;
    case TrajectoryFormat::Euroc: traj = readEuroc(path, lines, dup); break;
    case TrajectoryFormat::Kitti: traj = readKitti(path, lines); break;
    case TrajectoryFormat::Auto: break;
  }
  if (traj.empty()) throw InputError(path, "trajectory file has no poses");
  return traj;
}
}  // namespace

Trajectory readTrajectory(const std::string& path, TrajectoryFormat format, const TrajectoryReadOptions& options) {
  return parseLines(readDataLines(path), path, format, options);
}

Trajectory parseTrajectory(const std::string& text, const std::string& source, TrajectoryFormat format,
                           const TrajectoryReadOptions& options) {
  std::istringstream in(text);
  return parseLines(readDataLines(in, source), source, format, options);
}

void writeTrajectory(const std::string& path, const Trajectory& traj, TrajectoryFormat format) {
  if (traj.t_ns.size() != traj.T_world_cam.size())
    throw std::invalid_argument("writeTrajectory: t_ns and T_world_cam differ in size");
  if (format == TrajectoryFormat::Auto) {
    const std::string l = lower(path);
    format = (l.size() >= 4 && l.compare(l.size() - 4, 4, ".csv") == 0) ? TrajectoryFormat::Euroc
                                                                         : TrajectoryFormat::Tum;
  }
  std::string out;
  out.reserve(traj.size() * 120);
  if (format == TrajectoryFormat::Tum) {
    out += "# timestamp tx ty tz qx qy qz qw\n";
  } else if (format == TrajectoryFormat::Euroc) {
    out += "#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n";
  }
  for (size_t i = 0; i < traj.size(); ++i) {
    const SE3& T = traj.T_world_cam[i];
    const Quat& q = T.quat();
    const Vec3& t = T.translation();
    if (!T.isFinite())
      throw std::invalid_argument(fmt::format("writeTrajectory: pose {} of {} is not finite", i, path));
    switch (format) {
      case TrajectoryFormat::Tum:
        out += fmt::format("{} {} {} {} {} {} {} {}\n", formatSeconds(traj.t_ns[i]), formatDouble(t.x()),
                           formatDouble(t.y()), formatDouble(t.z()), formatDouble(q.x()), formatDouble(q.y()),
                           formatDouble(q.z()), formatDouble(q.w()));
        break;
      case TrajectoryFormat::Euroc:
        out += fmt::format("{},{},{},{},{},{},{},{}\n", traj.t_ns[i], formatDouble(t.x()), formatDouble(t.y()),
                           formatDouble(t.z()), formatDouble(q.w()), formatDouble(q.x()), formatDouble(q.y()),
                           formatDouble(q.z()));
        break;
      case TrajectoryFormat::Kitti: {
        const Eigen::Matrix<double, 3, 4> M = T.matrix3x4();
        for (int k = 0; k < 12; ++k) {
          out += formatDouble(M(k / 4, k % 4));
          out += k == 11 ? '\n' : ' ';
        }
        break;
      }
      case TrajectoryFormat::Auto: break;
    }
  }
  writeFileAtomic(path, out, true);
}

int64_t secToNs(double t_s) {
  if (!std::isfinite(t_s) || std::abs(t_s) > 9.2e9)
    throw InputError(fmt::format("timestamp {} s is not finite or out of range", t_s));
  return std::llround(t_s * 1e9);
}

int64_t parseSecondsToNs(const std::string& s_in) {
  // Exact decimal arithmetic: digits * 10^exp, scaled to nanoseconds and rounded half away from zero.
  const std::string s = trim(s_in);
  const auto bad = [&](const char* why) { return InputError("timestamp '" + s + "': " + why); };
  size_t i = 0;
  bool neg = false;
  if (i < s.size() && (s[i] == '+' || s[i] == '-')) neg = s[i++] == '-';
  std::string digits;
  int frac_digits = 0;
  bool seen_point = false, any_digit = false;
  for (; i < s.size(); ++i) {
    const char c = s[i];
    if (std::isdigit(static_cast<unsigned char>(c))) {
      any_digit = true;
      if (digits.empty() && c == '0') {
        if (seen_point) ++frac_digits;  // leading zeros carry no value but do shift the point
        continue;
      }
      digits.push_back(c);
      if (seen_point) ++frac_digits;
    } else if (c == '.' && !seen_point) {
      seen_point = true;
    } else {
      break;
    }
  }
  if (!any_digit) throw bad("not a number");
  int64_t exp10 = 0;
  if (i < s.size()) {
    if (s[i] != 'e' && s[i] != 'E') throw bad("not a number");
    ++i;
    if (!parseInt64(s.substr(i), exp10) || std::abs(exp10) > 100) throw bad("bad exponent");
    i = s.size();
  }
  // value = digits * 10^(exp10 - frac_digits); in ns: digits * 10^(exp10 - frac_digits + 9)
  int64_t p = exp10 - frac_digits + 9;
  if (digits.empty()) return 0;
  // Drop digits below 1 ns, remembering the first dropped one for rounding.
  int round_digit = 0;
  if (p < 0) {
    const int64_t drop = -p;
    if (drop > static_cast<int64_t>(digits.size())) {
      digits.clear();
    } else {
      const size_t keep = digits.size() - static_cast<size_t>(drop);
      round_digit = digits[keep] - '0';
      digits.resize(keep);
    }
    p = 0;
  }
  if (static_cast<int64_t>(digits.size()) + p > 19) throw bad("out of range");
  __int128 v = 0;
  for (char c : digits) v = v * 10 + (c - '0');
  for (int64_t k = 0; k < p; ++k) v *= 10;
  if (round_digit >= 5) v += 1;
  if (v > static_cast<__int128>(std::numeric_limits<int64_t>::max())) throw bad("out of range");
  return neg ? -static_cast<int64_t>(v) : static_cast<int64_t>(v);
}

}  // namespace dsmloop
