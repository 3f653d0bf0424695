// `dsmloop synth` through the built binary: output layout, config round trip, errors (exit 2).
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;

struct SynthRun {
  int code = -1;
  std::string out;  // stdout and stderr
};

SynthRun runSynth(const std::string& args) {
  const auto c = dsmloop::testing::runDsmloop("synth " + args);
  return {c.code, c.out};
}

std::string slurp(const fs::path& p) { return dsmloop::testing::slurpFile(p); }

int lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

class SynthCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(DSMLOOP_BINARY)) GTEST_SKIP() << "program not built: " << DSMLOOP_BINARY;
    dir_ = fs::temp_directory_path() / ("dsmloop_synth_cli_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // Small textures keep the test fast.
    std::ofstream(dir_ / "fast.yaml") << "scene:\n  texture_size: 256\n  texel_m: 0.01\n";
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string fast() const { return "--config " + (dir_ / "fast.yaml").string() + " "; }
  fs::path dir_;
};

TEST_F(SynthCli, ListsScenesAndTrajectories) {
  const SynthRun r = runSynth("--list");
  EXPECT_EQ(r.code, 0) << r.out;
  for (const char* s : {"room", "corridor", "aliasing", "circle", "figure8", "excursion", "corridor_laps"})
    EXPECT_NE(r.out.find(s), std::string::npos) << s;
}

TEST_F(SynthCli, WritesAEurocDatasetAndItsConfig) {
  const fs::path out = dir_ / "room";
  const SynthRun r = runSynth(fast() + "--scene room --trajectory figure8 --frames 4 --seed 3 --depth --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("wrote 4 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("textures: procedural"), std::string::npos) << r.out;
  const std::string csv = slurp(out / "mav0/cam0/data.csv");
  EXPECT_EQ(csv.rfind("#timestamp [ns],filename\n", 0), 0u);
  EXPECT_EQ(lines(csv), 5);
  EXPECT_EQ(lines(slurp(out / "mav0/state_groundtruth_estimate0/data.csv")), 5);
  EXPECT_EQ(lines(slurp(out / "groundtruth_tum.txt")), 5);  // a comment line and 4 poses
  const std::string yaml = slurp(out / "mav0/cam0/sensor.yaml");
  for (const char* key : {"T_BS:", "rate_hz: 20", "resolution: [752, 480]", "intrinsics: [458.654, 457.296, 367.215, 248.375]",
                          "distortion_model: radial-tangential", "distortion_coefficients: [-0.28340811"})
    EXPECT_NE(yaml.find(key), std::string::npos) << key;
  int images = 0, depths = 0;
  for (const auto& e : fs::directory_iterator(out / "mav0/cam0/data")) images += e.path().extension() == ".png";
  for (const auto& e : fs::directory_iterator(out / "mav0/cam0/depth")) depths += e.path().extension() == ".png";
  EXPECT_EQ(images, 4);
  EXPECT_EQ(depths, 4);
  // The written configuration reproduces the dataset exactly.
  const fs::path again = dir_ / "again";
  const SynthRun r2 = runSynth("--config " + (out / "synth_config.yaml").string() + " --out " + again.string());
  ASSERT_EQ(r2.code, 0) << r2.out;
  for (const auto& e : fs::directory_iterator(out / "mav0/cam0/data"))
    EXPECT_EQ(slurp(e.path()), slurp(again / "mav0/cam0/data" / e.path().filename())) << e.path();
  // An existing dataset is not overwritten without --force.
  const SynthRun r3 = runSynth(fast() + "--frames 2 --out " + out.string());
  EXPECT_EQ(r3.code, 2) << r3.out;
  EXPECT_NE(r3.out.find("--force"), std::string::npos);
  const SynthRun r4 = runSynth(fast() + "--frames 2 --force --out " + out.string());
  EXPECT_EQ(r4.code, 0) << r4.out;
  images = 0;
  for (const auto& e : fs::directory_iterator(out / "mav0/cam0/data")) images += e.path().extension() == ".png";
  EXPECT_EQ(images, 2);
}

TEST_F(SynthCli, BadInputExitsWithCode2AndOneLine) {
  const std::string out = " --out " + (dir_ / "x").string();
  const std::string bad_traj = (dir_ / "bad.txt").string();
  std::ofstream(bad_traj) << "0.0 1 2 3\n1.0 1 2 3\n";
  const std::string unwritable = (dir_ / "file_not_dir").string();
  std::ofstream(unwritable) << "x";
  for (const std::string& args :
       {fast() + "--scene castle --frames 2" + out, fast() + "--frames 0" + out, fast() + "--frames -3" + out,
        fast() + "--trajectory " + bad_traj + " --frames 2" + out,
        fast() + "--trajectory no_such_trajectory --frames 2" + out,
        fast() + "--scene corridor --trajectory circle --frames 2" + out,
        fast() + "--frames 2 --out " + unwritable, fast() + "--frames 2 --out /proc/dsmloop_synth_test",
        std::string("--config /nonexistent/synth.yaml") + out, fast() + "--frames 2"}) {
    const SynthRun r = runSynth(args);
    EXPECT_EQ(r.code, 2) << args << "\n" << r.out;
    EXPECT_EQ(lines(r.out), 1) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("error"), std::string::npos) << r.out;
  }
}

}  // namespace

TEST_F(SynthCli, HallAroundATrajectoryFileWithStereo) {
  // A 30 s TUM flight written here: the hall is built around it, both cameras are written, and
  // --frames 0 renders the whole file.
  {
    std::ofstream f(dir_ / "flight.txt");
    for (int i = 0; i <= 30; ++i)
      f << i << " " << 0.2 * i << " " << 0.1 * i << " 1.2 -0.5 0.5 -0.5 0.5\n";  // looking along +x, level
  }
  std::ofstream(dir_ / "short.yaml") << "scene:\n  texture_size: 256\n  texel_m: 0.01\ncamera:\n  rate_hz: 0.5\n";
  const SynthRun r = runSynth("--config " + (dir_ / "short.yaml").string() + " --scene hall --trajectory " +
                              (dir_ / "flight.txt").string() + " --frames 0 --stereo --out " + (dir_ / "hall").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("wrote 16 frames x 2 cameras"), std::string::npos) << r.out;  // 30 s at 0.5 Hz
  for (const char* cam : {"cam0", "cam1"}) {
    EXPECT_EQ(lines(slurp(dir_ / "hall" / "mav0" / cam / "data.csv")), 17) << cam;  // header + 16
    EXPECT_TRUE(fs::exists(dir_ / "hall" / "mav0" / cam / "sensor.yaml")) << cam;
  }
  // Built around a file only; a built-in trajectory is a clear error.
  const SynthRun bad = runSynth(fast() + "--scene hall --trajectory circle --out " + (dir_ / "bad").string());
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("built around a trajectory file"), std::string::npos) << bad.out;
}
