// `dsmloop info` through the built program.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace fs = std::filesystem;

#include "cli_runner.h"

namespace {
struct Result {
  int code = -1;
  std::string out, err;
};

Result run(const std::string& args) {
  const auto c = dsmloop::testing::runDsmloop(args, false);
  Result r;
  r.code = c.code;
  r.out = c.out;
  r.err = c.err;
  return r;
}

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() / ("dsmloop_info_cli_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

void writeFile(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << s;
}

/// A small EuRoC dataset: n frames at 20 Hz, 32x24 pixels, optional ground truth.
void makeEuroc(const fs::path& root, int n, bool gt) {
  std::string csv = "#timestamp [ns],filename\n", gtcsv = "#t,px,py,pz,qw,qx,qy,qz\n";
  for (int i = 0; i < n; ++i) {
    const long long t = 2000000000LL + i * 50000000LL;
    csv += std::to_string(t) + "," + std::to_string(t) + ".png\n";
    gtcsv += std::to_string(t) + ",0,0," + std::to_string(i) + ",1,0,0,0\n";
    cv::Mat img(24, 32, CV_8U, cv::Scalar(i * 10));
    fs::create_directories(root / "mav0/cam0/data");
    cv::imwrite((root / "mav0/cam0/data" / (std::to_string(t) + ".png")).string(), img);
  }
  writeFile(root / "mav0/cam0/data.csv", csv);
  writeFile(root / "mav0/cam0/sensor.yaml",
            "%YAML:1.0\nresolution: [32, 24]\nintrinsics: [30, 31, 15.5, 11.5]\n"
            "distortion_model: radial-tangential\ndistortion_coefficients: [-0.1, 0.01, 0, 0]\n");
  if (gt) writeFile(root / "mav0/state_groundtruth_estimate0/data.csv", gtcsv);
}
}  // namespace

TEST(InfoCli, DescribesAEurocDataset) {
  TempDir d;
  makeEuroc(d.path() / "seq", 11, true);
  const Result r = run("info " + (d.path() / "seq").string());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("format:        euroc"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("frames:        11\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("time span:     2.000000000 .. 2.500000000 s (0.500 s)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rate:          20.000 Hz"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("model:       radtan"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("output camera: 32x24"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ground truth:  yes, 11 poses"), std::string::npos) << r.out;
}

TEST(InfoCli, CutsReverseAndJson) {
  TempDir d;
  makeEuroc(d.path() / "seq", 10, false);
  Result r = run("info " + (d.path() / "seq").string() + " --reverse --start 2 --end 8 --max-frames 4");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("frames:        4 (reversed)"), std::string::npos) << r.out;
  // [2, 8) reversed: frames 7, 6, 5, 4.
  EXPECT_NE(r.out.find("first / last:  2350000000.png / 2200000000.png"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ground truth:  no"), std::string::npos) << r.out;
  // --check decodes every image and lists the broken one by name.
  writeFile(d.path() / "seq/mav0/cam0/data/2100000000.png", "broken");
  r = run("info " + (d.path() / "seq").string() + " --check");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("images:        9 of 10 readable, unreadable:\n  "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2100000000.png: cannot decode"), std::string::npos) << r.out;
  r = run("info " + (d.path() / "seq").string() + " --json --format euroc");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out.front(), '{');
  EXPECT_NE(r.out.find("\"frames\": 10"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"ground_truth\": null"), std::string::npos) << r.out;
}

TEST(InfoCli, BadInputExitsWithTwoAndOneLine) {
  TempDir d;
  const fs::path missing = d.path() / "does_not_exist";
  Result r = run("info " + missing.string());
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find(missing.string()), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;

  makeEuroc(d.path() / "seq", 3, false);
  writeFile(d.path() / "seq/mav0/cam0/sensor.yaml", "resolution: [32, 24]\nintrinsics: [30, .nan, 15.5, 11.5]\n");
  r = run("info " + (d.path() / "seq").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("sensor.yaml"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;

  r = run("info " + (d.path() / "seq").string() + " --camera 3");
  EXPECT_EQ(r.code, 2) << r.err;
  r = run("info " + (d.path() / "seq").string() + " --format nosuch");
  EXPECT_EQ(r.code, 2) << r.err;
}

TEST(InfoCli, SharedKitti) {
  const fs::path kitti = fs::path(DSMLOOP_SHARED_DATA) / "kitti00_0-199";
  if (!fs::exists(kitti)) GTEST_SKIP() << kitti.string() << " is absent: test skipped";
  const Result r = run("info " + kitti.string());
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("frames:        200\n"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("fx 718.856000"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ground truth:  yes, 200 poses"), std::string::npos) << r.out;
}
