// `dsmloop run` under faults, through the built binary: Ctrl-C / SIGTERM write the results so
// far and exit 128 + signal; a full disk or an output folder that cannot be made is one line and
// exit 2 and leaves no file that looks complete; odd frames in the middle of a sequence (another
// size, colour, 16 bits, fully dark, saturated) are converted or named and skipped; duplicated
// timestamps are refused.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;
using dsmloop::testing::runDsmloop;
using dsmloop::testing::slurpFile;

/// Files left under a temporary name (none may be).
std::vector<fs::path> partialFiles(const fs::path& dir) {
  std::vector<fs::path> v;
  if (!fs::exists(dir)) return v;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".partial") v.push_back(e.path());
  return v;
}

fs::path suiteDir() { return fs::temp_directory_path() / ("dsmloop_run_faults_" + std::to_string(::getpid())); }

// Runs `bash -c "CMD"` with stderr merged into stdout: its exit code (-1 if it did not exit
// normally) and its output.
std::pair<int, std::string> bashOutput(const std::string& cmd) {
  const std::string sh = "bash -c \"" + cmd + "\" 2>&1";
  FILE* p = ::popen(sh.c_str(), "r");
  if (p == nullptr) return {-1, "popen failed"};
  std::string text;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
  const int status = ::pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text};
}

class RunFaults : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!fs::exists(DSMLOOP_BINARY)) return;
    fs::remove_all(suiteDir());
    fs::create_directories(suiteDir());
    // A short rendered loop (exact pinhole camera): long enough to interrupt in the middle.
    const auto r = runDsmloop("synth --scene room --trajectory circle --frames 160 --seed 2 --pinhole --out " + seq().string());
    rendered_ = r.code == 0;
    if (!rendered_) std::fprintf(stderr, "synth failed: %s\n", r.out.c_str());
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(suiteDir(), ec);
  }
  void SetUp() override {
    if (!fs::exists(DSMLOOP_BINARY)) GTEST_SKIP() << "program not built: " << DSMLOOP_BINARY;
    ASSERT_TRUE(rendered_);
  }
  static fs::path seq() { return suiteDir() / "seq"; }
  static fs::path images() { return seq() / "mav0/cam0/data"; }
  static std::vector<fs::path> imageFiles(const fs::path& dir) {
    std::vector<fs::path> v;
    for (const auto& e : fs::directory_iterator(dir)) v.push_back(e.path());
    std::sort(v.begin(), v.end());
    return v;
  }
  /// A copy of the rendered sequence to damage.
  static fs::path copySequence(const std::string& name) {
    const fs::path dst = suiteDir() / name;
    fs::remove_all(dst);
    fs::copy(seq(), dst, fs::copy_options::recursive);
    return dst;
  }
  static bool rendered_;
};
bool RunFaults::rendered_ = false;

struct Interrupted {
  int status = 0;
  std::string err;
};

/// Starts `dsmloop --log-level debug run ...`, sends `sig` once the mapper has finished `after_ba`
/// bundle adjustments (read from its debug log), and waits for it.
Interrupted runAndSignal(const std::vector<std::string>& args, int sig, int after_ba) {
  int fds[2];
  if (::pipe(fds) != 0) return {};
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[1], 2);
    ::close(fds[0]);
    ::close(fds[1]);
    std::vector<char*> argv;
    static const std::string bin = DSMLOOP_BINARY;
    argv.push_back(const_cast<char*>(bin.c_str()));
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  Interrupted r;
  int bas = 0;
  bool sent = false;
  char buf[4096];
  ssize_t n;
  std::string line;
  while ((n = ::read(fds[0], buf, sizeof buf)) > 0) {
    r.err.append(buf, static_cast<size_t>(n));
    for (ssize_t i = 0; i < n; ++i) {
      if (buf[i] != '\n') {
        line += buf[i];
        continue;
      }
      if (line.find("BA: ") != std::string::npos) ++bas;
      line.clear();
      if (!sent && bas >= after_ba) {
        ::kill(pid, sig);
        sent = true;
      }
    }
  }
  ::close(fds[0]);
  ::waitpid(pid, &r.status, 0);
  return r;
}

void expectInterruptedRun(const fs::path& out, const Interrupted& r, int sig, const char* name) {
  ASSERT_TRUE(WIFEXITED(r.status)) << "killed instead of exiting: " << r.err.substr(r.err.size() > 2000 ? r.err.size() - 2000 : 0);
  EXPECT_EQ(WEXITSTATUS(r.status), 128 + sig);
  EXPECT_NE(r.err.find(std::string("interrupted by ") + name), std::string::npos);
  for (const char* f : {"trajectory.txt", "keyframes.txt", "map.ply", "tracking.csv", "run.json", "config.yaml"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_TRUE(partialFiles(out).empty());
  const auto j = nlohmann::json::parse(slurpFile(out / "run.json"));
  EXPECT_TRUE(j.at("interrupted").get<bool>());
  EXPECT_EQ(j.at("interrupt_signal").get<std::string>(), name);
  const size_t processed = j.at("frames_processed").get<size_t>();
  EXPECT_GT(processed, 10u);
  EXPECT_LT(processed, j.at("frames").get<size_t>());
  // The poses of the frames processed are there (all of them tracked on this easy loop).
  size_t poses = 0;
  std::ifstream tr(out / "trajectory.txt");
  for (std::string l; std::getline(tr, l);) poses += !l.empty() && l[0] != '#';
  EXPECT_GT(poses, processed / 2);
  EXPECT_LE(poses, processed);
}

TEST_F(RunFaults, CtrlCWritesTheResultsSoFarAndExits130) {
  const fs::path out = suiteDir() / "int";
  const Interrupted r = runAndSignal({"--log-level", "debug", "run", seq().string(), "--out", out.string(), "--loop", "off", "--no-progress"},
                                     SIGINT, 4);
  expectInterruptedRun(out, r, SIGINT, "SIGINT");
}

TEST_F(RunFaults, SigtermWritesTheResultsSoFarAndExits143) {
  const fs::path out = suiteDir() / "term";
  const Interrupted r = runAndSignal({"--log-level", "debug", "run", seq().string(), "--out", out.string(), "--no-progress"}, SIGTERM, 4);
  expectInterruptedRun(out, r, SIGTERM, "SIGTERM");
}

TEST_F(RunFaults, AFullDiskIsOneLineNamingTheFileAndLeavesNoFileThatLooksComplete) {
  // The file size limit stands in for a full disk: writes past it fail (EFBIG) as they would
  // with no space left. 64 KB: the configuration and the trajectory fit, the map's points not.
  const fs::path out = suiteDir() / "full";
  const std::string cmd = "trap '' XFSZ; ulimit -f 64; exec " + std::string(DSMLOOP_BINARY) + " run " + seq().string() + " --out " +
                          out.string() + " --loop off --no-progress";
  const auto [code, text] = bashOutput(cmd);
  EXPECT_EQ(code, 2) << text;
  const std::string line = "dsmloop: error: " + (out / "map.ply").string() + ": write failed: File too large";
  EXPECT_NE(text.find(line), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(out / "map.ply"));
  EXPECT_TRUE(partialFiles(out).empty());
  EXPECT_TRUE(fs::exists(out / "trajectory.txt"));  // written before the map: not lost
}

TEST_F(RunFaults, AnOutputFolderThatCannotBeMadeIsRefusedBeforeAnyWork) {
  std::ofstream(suiteDir() / "a_file") << "x";
  const auto t0 = std::chrono::steady_clock::now();
  const auto r = runDsmloop("run " + seq().string() + " --out " + (suiteDir() / "a_file" / "sub").string(), false);
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("cannot create the output folder"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_LT(s, 20.0);  // refused before the run, not after it (generous bound for a loaded machine)
}

TEST_F(RunFaults, OddFramesInTheMiddleAreConvertedOrNamedAndSkipped) {
  const fs::path d = copySequence("odd");
  const std::vector<fs::path> files = imageFiles(d / "mav0/cam0/data");
  ASSERT_GE(files.size(), 100u);
  const cv::Mat grey = cv::imread(files[40].string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(grey.type(), CV_8UC1);
  // Frame 30: another size. Frame 40: colour (3 channels). Frame 50: 16 bits. Frame 60: fully
  // dark. Frame 70: saturated.
  cv::Mat small, colour, deep;
  cv::resize(cv::imread(files[30].string(), cv::IMREAD_UNCHANGED), small, cv::Size(grey.cols / 2, grey.rows / 2));
  cv::imwrite(files[30].string(), small);
  cv::cvtColor(grey, colour, cv::COLOR_GRAY2BGR);
  cv::imwrite(files[40].string(), colour);
  cv::imread(files[50].string(), cv::IMREAD_UNCHANGED).convertTo(deep, CV_16U, 257.0);
  cv::imwrite(files[50].string(), deep);
  cv::imwrite(files[60].string(), cv::Mat(grey.size(), CV_8UC1, cv::Scalar(0)));
  cv::imwrite(files[70].string(), cv::Mat(grey.size(), CV_8UC1, cv::Scalar(255)));

  const fs::path out = suiteDir() / "odd_out";
  const auto r = runDsmloop("run " + d.string() + " --out " + out.string() + " --loop off --no-progress");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(slurpFile(out / "run.json"));
  EXPECT_EQ(j.at("frames_skipped").get<int>(), 3) << r.out;
  EXPECT_EQ(j.at("lost").get<int>(), 0) << r.out;
  const std::string n30 = files[30].filename().string(), n60 = files[60].filename().string(), n70 = files[70].filename().string();
  EXPECT_NE(r.out.find(n30 + ": image is " + std::to_string(grey.cols / 2) + "x" + std::to_string(grey.rows / 2)), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(n60 + ": blank image (every pixel is 0)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(n70 + ": blank image (every pixel is 255)"), std::string::npos) << r.out;
  // The colour and the 16-bit frames are tracked (converted to 8-bit grey).
  std::ifstream csv(out / "tracking.csv");
  std::map<int, std::string> rows;  // frame index -> row
  for (std::string l; std::getline(csv, l);)
    if (!l.empty() && l[0] != '#') rows[std::stoi(l.substr(0, l.find(',')))] = l;
  ASSERT_EQ(rows.size(), files.size());
  for (int i : {40, 50}) {
    // frame,timestamp,tracked,...
    const std::string& row = rows.at(i);
    const size_t c1 = row.find(','), c2 = row.find(',', c1 + 1);
    EXPECT_EQ(row.substr(c2 + 1, 1), "1") << row;
  }
}

TEST_F(RunFaults, LoopClosureAskedForWithoutAVocabularyIsRefused) {
  // --vocab none with --loop on.
  auto r = runDsmloop("run " + seq().string() + " --out " + (suiteDir() / "novocab").string() + " --loop on --vocab none", false);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("--loop on"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(suiteDir() / "novocab" / "trajectory.txt"));
  // A binary copied away from its data/vocab finds no default vocabulary: refused with --loop
  // on (by default it warns and runs without loop closure).
  if (fs::exists("/usr/local/share/dsmloop/vocab/default.dsmvoc") || fs::exists("/usr/share/dsmloop/vocab/default.dsmvoc"))
    GTEST_SKIP() << "a vocabulary is installed: a copied binary finds it";
  const fs::path bin = suiteDir() / "copied" / "bin" / "dsmloop";
  fs::create_directories(bin.parent_path());
  fs::copy_file(DSMLOOP_BINARY, bin, fs::copy_options::overwrite_existing);
  const auto [code, text] =
      bashOutput(bin.string() + " run " + seq().string() + " --out " + (suiteDir() / "copied_out").string() + " --no-progress --loop on");
  EXPECT_EQ(code, 2) << text;
  EXPECT_NE(text.find("--loop on: default vocabulary data/vocab/default.dsmvoc not found"), std::string::npos) << text;
}

TEST_F(RunFaults, DuplicatedTimestampsAreOneLineAndExit2) {
  const fs::path d = copySequence("dup");
  const fs::path csv = d / "mav0/cam0/data.csv";
  std::string text = slurpFile(csv);
  // Give the second frame the first frame's timestamp.
  std::vector<std::string> lines;
  size_t a = 0;
  for (size_t b; (b = text.find('\n', a)) != std::string::npos; a = b + 1) lines.push_back(text.substr(a, b - a));
  ASSERT_GE(lines.size(), 3u);
  const std::string t0 = lines[1].substr(0, lines[1].find(','));
  lines[2] = t0 + lines[2].substr(lines[2].find(','));
  std::ofstream f(csv);
  for (const std::string& l : lines) f << l << "\n";
  f.close();
  const auto r = runDsmloop("run " + d.string() + " --out " + (suiteDir() / "dup_out").string(), false);
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_NE(r.err.find("duplicated timestamp " + t0 + " ns (frames 0 and 1)"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
}

}  // namespace
