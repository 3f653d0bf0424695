#pragma once
// A fabricated `dsmloop run` output folder for the viewer's tests: 12 keyframes and 36 frames on a
// curve, 500 map points, loops.csv with two accepted loops and one rejected, run.json with the
// camera, the window (the last 4 keyframes) and two covisible keyframes (1 and 2).
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "dsmloop/io/trajectory.h"

namespace dsmloop::testing {

inline Vec3 fakePointOf(size_t i) {
  return Vec3(0.25 + 1.5 * std::sin(0.37 * static_cast<double>(i)), -1.5 + 0.4 * std::cos(0.11 * static_cast<double>(i)),
              3.0 + 0.01 * static_cast<double>(i));
}

struct FakeRun {
  std::filesystem::path dir;
  size_t keyframes = 12, frames = 36, points = 500;

  static int64_t frameTime(size_t f) { return 1500000000000000000LL + static_cast<int64_t>(f) * 100000000LL; }
  static SE3 framePose(size_t f) {
    const double a = 0.05 * static_cast<double>(f);
    return SE3(Quat(Eigen::AngleAxisd(-a, Vec3::UnitY())), Vec3(2 * std::sin(a), 0.1 * std::sin(4 * a), 2 - 2 * std::cos(a)));
  }

  explicit FakeRun(const std::string& name) {
    dir = std::filesystem::temp_directory_path() / ("dsmloop_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    Trajectory traj, kfs;
    for (size_t f = 0; f < frames; ++f) {
      traj.push_back(frameTime(f), framePose(f));
      if (f % 3 == 0) kfs.push_back(frameTime(f), framePose(f));
    }
    writeTrajectory((dir / "trajectory.txt").string(), traj, TrajectoryFormat::Tum);
    writeTrajectory((dir / "keyframes.txt").string(), kfs, TrajectoryFormat::Tum);
    std::ofstream ply(dir / "map.ply");
    ply << "ply\nformat ascii 1.0\ncomment fabricated\nelement vertex " << points
        << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
    char buf[128];
    for (size_t i = 0; i < points; ++i) {
      const Vec3 p = fakePointOf(i);
      std::snprintf(buf, sizeof buf, "%.17g %.17g %.17g %zu %zu %zu\n", p.x(), p.y(), p.z(), i % 256, i % 256, i % 256);
      ply << buf;
    }
    ply.close();
    auto kt = [&](size_t k) { return std::to_string(frameTime(3 * k)); };
    std::ofstream(dir / "loops.csv")
        << "query_kf,match_kf,query_t_ns,match_t_ns,bow_score,orb_matches,pnp_inliers_query,pnp_inliers_match,"
           "projection_matches,sim3_inliers,mean_residual_px,scale,accepted,reason,tx,ty,tz,direct\n"
        << "9,1," << kt(9) << "," << kt(1) << ",0.1,80,40,40,90,60,0.8,1.0,1,-,0,0,0,ok\n"
        << "10,2," << kt(10) << "," << kt(2) << ",0.1,3,0,0,0,0,0,1.0,0,few_matches,0,0,0,-\n"
        << "11,0," << kt(11) << "," << kt(0) << ",0.1,80,40,40,90,60,0.8,1.0,1,-,0,0,0,ok\n";
    nlohmann::json j;
    j["dataset"] = "no/such/dataset";
    j["config"] = {{"dataset", {{"camera", 0}}}};
    j["camera"] = {{"refined", {{"fx", 500.0}, {"fy", 500.0}, {"cx", 320.0}, {"cy", 240.0}, {"width", 640}, {"height", 480}}}};
    j["window_t_ns"] = nlohmann::json::array();
    for (size_t k = keyframes - 4; k < keyframes; ++k) j["window_t_ns"].push_back(frameTime(3 * k));
    j["covisible_t_ns"] = {frameTime(3 * 1), frameTime(3 * 2)};  // keyframes 1 and 2
    std::ofstream(dir / "run.json") << j.dump(2);
  }
  ~FakeRun() {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
};

inline std::string decodeBase64(const std::string& s) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    return c == '+' ? 62 : c == '/' ? 63 : -1;
  };
  std::string out;
  uint32_t acc = 0;
  int bits = 0;
  for (char c : s) {
    const int v = val(c);
    if (v < 0) break;  // '=' padding
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out += static_cast<char>((acc >> bits) & 0xff);
    }
  }
  return out;
}

}  // namespace dsmloop::testing
