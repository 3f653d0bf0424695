#pragma once
// Helpers for the io tests: temporary folders and tiny synthetic datasets.
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <string>

namespace dsmloop::test {

namespace fs = std::filesystem;

class TempDir {
 public:
  explicit TempDir(const std::string& name) {
    static std::atomic<int> counter{0};
    path_ = fs::temp_directory_path() /
            ("dsmloop_io_" + name + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& s) const { return path_ / s; }

 private:
  fs::path path_;
};

inline void writeFile(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream f(p, std::ios::binary);
  f << s;
}

/// A w x h grey image filled with `value` plus a small gradient (so frames differ).
inline cv::Mat testImage(int w, int h, int value) {
  cv::Mat m(h, w, CV_8U);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) m.at<uint8_t>(y, x) = static_cast<uint8_t>((value + x + 2 * y) % 256);
  return m;
}

inline void writeImage(const fs::path& p, const cv::Mat& m) {
  fs::create_directories(p.parent_path());
  cv::imwrite(p.string(), m);
}

inline std::string pinholeYaml(int w, int h, const std::string& extra = "") {
  return "%YAML:1.0\nresolution: [" + std::to_string(w) + ", " + std::to_string(h) +
         "]\ncamera_model: pinhole\nintrinsics: [40.0, 41.0, " + std::to_string(w / 2.0 - 0.5) + ", " +
         std::to_string(h / 2.0 - 0.5) + "]\ndistortion_model: radial-tangential\n"
         "distortion_coefficients: [0.0, 0.0, 0.0, 0.0]\n" + extra;
}

/// EuRoC layout with n frames (cam0), timestamps 1000000000 + i * 50 ms, image i filled with 10 i.
inline void makeEuroc(const fs::path& root, int n, int w = 32, int h = 24, const std::string& yaml_extra = "") {
  const fs::path cam = root / "mav0" / "cam0";
  std::string csv = "#timestamp [ns],filename\n";
  for (int i = 0; i < n; ++i) {
    const long long t = 1000000000LL + i * 50000000LL;
    csv += std::to_string(t) + "," + std::to_string(t) + ".png\n";
    writeImage(cam / "data" / (std::to_string(t) + ".png"), testImage(w, h, 10 * i));
  }
  writeFile(cam / "data.csv", csv);
  writeFile(cam / "sensor.yaml", pinholeYaml(w, h, yaml_extra));
}

}  // namespace dsmloop::test
