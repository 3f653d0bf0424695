// `dsmloop vocab train|info` through the built binary.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;

struct VocabCmdResult {
  int code = -1;
  std::string out;  // stdout and stderr
};

VocabCmdResult runVocabCmd(const std::string& args) {
  const auto c = dsmloop::testing::runDsmloop(args);
  return {c.code, c.out};
}

std::string slurpFile(const fs::path& p) { return dsmloop::testing::slurpFile(p); }

class VocabCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(DSMLOOP_BINARY)) GTEST_SKIP() << "program not built: " << DSMLOOP_BINARY;
    dir_ = fs::temp_directory_path() / ("dsmloop_vocab_cli_" + std::to_string(::getpid()));
    fs::create_directories(dir_ / "images" / "sub");
    std::mt19937 rng(5);
    for (int i = 0; i < 6; ++i) {
      cv::Mat img(240, 320, CV_8UC1, cv::Scalar(static_cast<int>(rng() % 100)));
      for (int j = 0; j < 40; ++j)
        cv::rectangle(img,
                      cv::Rect(static_cast<int>(rng() % 300), static_cast<int>(rng() % 220),
                               5 + static_cast<int>(rng() % 30), 5 + static_cast<int>(rng() % 30)),
                      cv::Scalar(static_cast<int>(rng() % 256)), cv::FILLED);
      // Half in a subfolder, in two formats: the folder is searched recursively.
      const fs::path f = i % 2 ? dir_ / "images" / "sub" / ("im" + std::to_string(i) + ".pgm")
                               : dir_ / "images" / ("im" + std::to_string(i) + ".png");
      cv::imwrite(f.string(), img);
    }
    std::ofstream(dir_ / "images" / "notes.txt") << "not an image\n";
    fs::create_directories(dir_ / "empty");
  }
  void TearDown() override {
    std::error_code ec;
    if (!dir_.empty()) fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

std::string lineWith(const std::string& s, const std::string& key) {
  const size_t a = s.find(key);
  if (a == std::string::npos) return "";
  return s.substr(a, s.find('\n', a) - a);
}

TEST_F(VocabCli, TrainIsReproducibleAndInfoShowsProvenance) {
  const std::string a = (dir_ / "a.dsmvoc").string(), b = (dir_ / "b.dsmvoc").string();
  const std::string common =
      " vocab train " + (dir_ / "images").string() + " -k 4 -L 3 --seed 9 --quiet --out ";
  const VocabCmdResult ra = runVocabCmd(common + a);
  ASSERT_EQ(ra.code, 0) << ra.out;
  EXPECT_NE(ra.out.find("k=4 L=3"), std::string::npos) << ra.out;
  const VocabCmdResult rb = runVocabCmd(common + b);
  ASSERT_EQ(rb.code, 0) << rb.out;
  const std::string bytes_a = slurpFile(a);
  ASSERT_GT(bytes_a.size(), 100u);
  const VocabCmdResult ia = runVocabCmd("vocab info " + a), ib = runVocabCmd("vocab info " + b);
  ASSERT_EQ(ia.code, 0) << ia.out;
  EXPECT_NE(ia.out.find("k: 4"), std::string::npos) << ia.out;
  EXPECT_NE(ia.out.find("L: 3"), std::string::npos);
  EXPECT_NE(ia.out.find("images: 6 (0 skipped)"), std::string::npos) << ia.out;
  EXPECT_NE(ia.out.find("image folder, 6 images"), std::string::npos) << ia.out;
  EXPECT_NE(ia.out.find("command: dsmloop vocab train"), std::string::npos);
  EXPECT_NE(ia.out.find("--seed 9"), std::string::npos);
  EXPECT_FALSE(lineWith(ia.out, "words:").empty());
  // Same inputs and seed: the same tree (only the --out path in the provenance differs).
  EXPECT_EQ(lineWith(ia.out, "words:"), lineWith(ib.out, "words:"));
  EXPECT_EQ(lineWith(ia.out, "nodes:"), lineWith(ib.out, "nodes:"));
  EXPECT_EQ(slurpFile(a).size(), slurpFile(b).size());
  // Training again into the same path gives the identical file, bit for bit.
  const VocabCmdResult rc = runVocabCmd(common + a);
  ASSERT_EQ(rc.code, 0) << rc.out;
  EXPECT_EQ(slurpFile(a), bytes_a);

  // --step and --max-images reduce the image count.
  const std::string c = (dir_ / "c.dsmvoc").string();
  ASSERT_EQ(runVocabCmd(common + c + " --step 2").code, 0);
  EXPECT_NE(runVocabCmd("vocab info " + c).out.find("images: 3 (0 skipped)"), std::string::npos);
  ASSERT_EQ(runVocabCmd(common + c + " --max-images 2").code, 0);
  EXPECT_NE(runVocabCmd("vocab info " + c).out.find("images: 2 (0 skipped)"), std::string::npos);
}

TEST_F(VocabCli, BadInputExitsTwoWithOneLine) {
  const std::string out = (dir_ / "x.dsmvoc").string();
  VocabCmdResult r = runVocabCmd("vocab train " + (dir_ / "missing").string() + " --quiet --out " + out);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("no such image, folder or dataset"), std::string::npos) << r.out;
  r = runVocabCmd("vocab train " + (dir_ / "empty").string() + " --quiet --out " + out);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_NE(r.out.find("no images"), std::string::npos) << r.out;
  r = runVocabCmd("vocab train " + (dir_ / "images").string() + " -k 1 --quiet --out " + out);
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_FALSE(fs::exists(out));

  // A corrupted or truncated vocabulary file is refused by `info` with one line.
  r = runVocabCmd("vocab train " + (dir_ / "images").string() + " -k 3 -L 2 --quiet --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  std::string bytes = slurpFile(out);
  bytes[bytes.size() / 2] ^= 0x5a;
  std::ofstream(dir_ / "bad.dsmvoc", std::ios::binary) << bytes;
  r = runVocabCmd("vocab info " + (dir_ / "bad.dsmvoc").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("checksum"), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  std::ofstream(dir_ / "short.dsmvoc", std::ios::binary) << slurpFile(out).substr(0, 50);
  r = runVocabCmd("vocab info " + (dir_ / "short.dsmvoc").string());
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("truncated"), std::string::npos) << r.out;
  r = runVocabCmd("vocab info " + (dir_ / "nothing.dsmvoc").string());
  EXPECT_EQ(r.code, 2);
}

TEST_F(VocabCli, TrainsFromADatasetFolder) {
  const fs::path desk = fs::path(DSMLOOP_SHARED_DATA) / "desk_checkerboard";
  if (!fs::exists(desk)) GTEST_SKIP() << "shared data not available: " << desk;
  const std::string out = (dir_ / "d.dsmvoc").string();
  const VocabCmdResult r =
      runVocabCmd("vocab train " + desk.string() + " --max-images 5 -k 4 -L 2 --quiet --out " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  const VocabCmdResult i = runVocabCmd("vocab info " + out);
  EXPECT_NE(i.out.find("euroc dataset, 736 images"), std::string::npos) << i.out;
  EXPECT_NE(i.out.find("images: 5 (0 skipped)"), std::string::npos) << i.out;
}

TEST_F(VocabCli, ShippedDefaultVocabularyLoads) {
  const fs::path p = fs::path(DSMLOOP_SOURCE_DIR) / "data" / "vocab" / "default.dsmvoc";
  if (!fs::exists(p)) GTEST_SKIP() << "no shipped vocabulary at " << p;
  const VocabCmdResult r = runVocabCmd("vocab info " + p.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("command: dsmloop vocab train"), std::string::npos) << r.out;
}

}  // namespace
