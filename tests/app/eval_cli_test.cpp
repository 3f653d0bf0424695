// `dsmloop eval` end to end: exit codes, one-line errors, JSON output, agreement with evo.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

namespace {

namespace fs = std::filesystem;

struct RunResult {
  int code = -1;
  std::string out;  ///< stdout and stderr
};

RunResult run(const std::string& args) {
  const std::string cmd = std::string(DSMLOOP_BINARY) + " " + args + " 2>&1";
  RunResult r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string fmt(int i, double x, double y, double z) {
  char buf[200];
  std::snprintf(buf, sizeof buf, "%d.0 %.17g %.17g %.17g 0 0 0 1\n", i, x, y, z);
  return buf;
}

class EvalCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(DSMLOOP_BINARY)) GTEST_SKIP() << "program not built: " << DSMLOOP_BINARY;
    dir_ = fs::path(::testing::TempDir()) /
           ("dsmloop_evalcli_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!dir_.empty()) fs::remove_all(dir_);
  }
  std::string write(const std::string& name, const std::string& text) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

TEST_F(EvalCli, BadInputExitsTwoWithOneLine) {
  const std::string good = write("good.txt", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 0 0 0 0 0 1\n");
  const std::string bad = write("bad.txt", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 1\n");
  for (const std::string& args :
       {"eval " + good + " " + (dir_ / "missing.txt").string(), "eval " + good + " " + bad,
        "eval " + good + " " + good + " -r nonsense", "eval " + good + " " + good + " --metric xyz",
        "eval " + good + " " + good + " --delta 0", "eval " + good + " " + good + " -a --align-origin",
        "eval " + good + " " + good + " --ref-format csv"}) {
    const RunResult r = run(args);
    EXPECT_EQ(r.code, 2) << args << "\n" << r.out;
    EXPECT_NE(r.out.find("error"), std::string::npos) << args << "\n" << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << args << "\n" << r.out;
  }
  // the line names the file and the line of the problem
  EXPECT_NE(run("eval " + good + " " + bad).out.find(bad + ":2"), std::string::npos);
  EXPECT_EQ(run("eval").code, 2);  // missing positional arguments
}

TEST_F(EvalCli, JsonAndAlignedOutput) {
  // est = reference shrunk by 2 and shifted: Sim(3) alignment removes it entirely
  std::string ref, est;
  for (int i = 0; i < 20; ++i) {
    const double x = 0.1 * i, y = 0.05 * i * i, z = std::sin(0.3 * i);
    ref += fmt(i, x, y, z);
    est += fmt(i, 0.5 * x + 1, 0.5 * y - 2, 0.5 * z + 3);
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  const std::string json = (dir_ / "r.json").string(), aligned = (dir_ / "al.txt").string();
  const RunResult r = run("eval " + rp + " " + ep + " -a -s --json " + json + " --save-aligned " + aligned);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("with Sim(3) Umeyama alignment"), std::string::npos) << r.out;
  std::ifstream f(json);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["associated_pairs"], 20);
  EXPECT_LT(j["ape"]["rmse"].get<double>(), 1e-9);
  EXPECT_NEAR(j["alignment"]["scale"].get<double>(), 2.0, 1e-9);
  EXPECT_EQ(j["rpe"]["count"], 19);
  EXPECT_TRUE(fs::exists(aligned));
  // without alignment the error is large
  const RunResult u = run("eval " + rp + " " + ep + " --metric ape --json " + json);
  ASSERT_EQ(u.code, 0) << u.out;
  std::ifstream g(json);
  EXPECT_GT(nlohmann::json::parse(g)["ape"]["rmse"].get<double>(), 1.0);
}

TEST_F(EvalCli, SvgPlotIsWrittenAndDeterministic) {
  std::string ref, est;
  for (int i = 0; i < 15; ++i) {
    ref += fmt(i, std::cos(0.3 * i), std::sin(0.3 * i), 0.1 * i);
    est += fmt(i, std::cos(0.3 * i) + 0.01 * i, std::sin(0.3 * i), 0.1 * i);
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  const std::string a = (dir_ / "a.svg").string(), b = (dir_ / "b.svg").string();
  ASSERT_EQ(run("eval " + rp + " " + ep + " -a --plot " + a).code, 0);
  ASSERT_EQ(run("eval " + rp + " " + ep + " -a --plot " + b).code, 0);
  std::ifstream fa(a), fb(b);
  const std::string sa((std::istreambuf_iterator<char>(fa)), {}), sb((std::istreambuf_iterator<char>(fb)), {});
  EXPECT_EQ(sa, sb);
  EXPECT_EQ(sa.rfind("<svg", 0), 0u);
  EXPECT_NE(sa.find("id=\"reference\""), std::string::npos);
  size_t lines = 0;
  for (size_t p = sa.find("<line"); p != std::string::npos; p = sa.find("<line", p + 1)) ++lines;
  EXPECT_EQ(lines, 14u);  // one segment between consecutive estimate poses
  EXPECT_NE(sa.find("</svg>"), std::string::npos);
  EXPECT_EQ(run("eval " + rp + " " + ep + " --plot " + a + " --plot-plane ab").code, 2);
}

TEST_F(EvalCli, ConfigFileOverridesFlags) {
  std::string ref, est;
  for (int i = 0; i < 10; ++i) {
    ref += fmt(i, 0.1 * i, 0.02 * i * i, 0.0);
    est += fmt(i, 0.1 * i + 5, 0.02 * i * i, 0.0);
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  const std::string json = (dir_ / "r.json").string();
  const std::string cfg = write("eval.yaml", "eval:\n  align: true\n  delta: 2\n");
  const RunResult r = run("eval " + rp + " " + ep + " --config " + cfg + " --json " + json);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream f(json);
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_LT(j["ape"]["rmse"].get<double>(), 1e-9);  // aligned, so the 5 m offset is gone
  EXPECT_EQ(j["rpe"]["count"], 4);                  // pairs (0,2) (2,4) (4,6) (6,8)
  const std::string typo = write("typo.yaml", "allign: true\n");
  const RunResult t = run("eval " + rp + " " + ep + " --config " + typo);
  EXPECT_EQ(t.code, 2) << t.out;
  EXPECT_NE(t.out.find("allign"), std::string::npos) << t.out;
}

TEST_F(EvalCli, AgreesWithEvoOnItsTestData) {
  const std::string d = std::string(DSMLOOP_SHARED_DATA) + "/reference/evo/";
  if (!fs::exists(d + "freiburg1_xyz-groundtruth.txt")) GTEST_SKIP() << "shared data absent: " << d;
  const std::string json = (dir_ / "fr1.json").string();
  const RunResult r = run("eval " + d + "freiburg1_xyz-groundtruth.txt " + d + "freiburg1_xyz-ORB_kf_mono.txt -as --json " + json);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream f(json);
  const nlohmann::json j = nlohmann::json::parse(f);
  // evo_ape tum ... -as: rmse 0.009754581898685104 over 32 poses; evo_rpe tum ... -as: 0.013834917845973996
  EXPECT_EQ(j["ape"]["count"], 32);
  EXPECT_NEAR(j["ape"]["rmse"].get<double>(), 0.009754581898685104, 1e-12);
  EXPECT_NEAR(j["rpe"]["rmse"].get<double>(), 0.013834917845973996, 1e-12);
  // V102.txt repeats a timestamp: accepted with a warning (as evo does), refused with --strict-stamps
  EXPECT_EQ(run("eval " + d + "V102_groundtruth.csv " + d + "V102.txt --strict-stamps").code, 2);
  const RunResult v = run("eval " + d + "V102_groundtruth.csv " + d + "V102.txt -as --json " + json);
  ASSERT_EQ(v.code, 0) << v.out;
  EXPECT_NE(v.out.find("V102.txt: 4 repeated timestamps"), std::string::npos) << v.out;
  std::ifstream g(json);
  EXPECT_NEAR(nlohmann::json::parse(g)["ape"]["rmse"].get<double>(), 0.08384138804295288, 1e-10);
}

}  // namespace
