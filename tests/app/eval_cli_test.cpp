// `dsmloop eval` end to end: exit codes, one-line errors, JSON output, agreement with evo.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>
#include <sys/wait.h>

#include "cli_runner.h"

namespace {

namespace fs = std::filesystem;

struct RunResult {
  int code = -1;
  std::string out;  ///< stdout and stderr
};

RunResult run(const std::string& args) {
  const auto c = dsmloop::testing::runDsmloop(args);
  return {c.code, c.out};
}

/// stdout alone (stderr to a file, returned in err).
RunResult runStdout(const std::string& args, const std::string& err_file, std::string* err) {
  const auto c = dsmloop::testing::runDsmloop(args, false);
  *err = c.err;
  std::ofstream(err_file) << c.err;  // callers may read the file too
  return {c.code, c.out};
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
  /// Runs and parses stdout, which must be exactly one JSON object.
  nlohmann::json runJson(const std::string& args) {
    std::string err;
    const RunResult r = runStdout(args, (dir_ / "stderr.txt").string(), &err);
    EXPECT_EQ(r.code, 0) << args << "\n" << r.out << err;
    try {
      return nlohmann::json::parse(r.out);
    } catch (const std::exception& e) {
      ADD_FAILURE() << args << ": stdout is not one JSON object (" << e.what() << "):\n" << r.out;
      return {};
    }
  }
  nlohmann::json readJson(const std::string& path) {
    std::ifstream f(path);
    return nlohmann::json::parse(f);
  }
  /// ref: a curve; est: the same shrunk by 2, shifted, with a deterministic wobble.
  void writeScaledPair(std::string* rp, std::string* ep, int n = 40) {
    std::string ref, est;
    for (int i = 0; i < n; ++i) {
      const double x = 0.1 * i, y = 0.02 * i * i, z = std::sin(0.3 * i);
      const double w = 0.01 * std::sin(1.7 * i);
      ref += fmt(i, x, y, z);
      est += fmt(i, 0.5 * x + 1 + w, 0.5 * y - 2, 0.5 * z + 3 - w);
    }
    *rp = write("ref.txt", ref), *ep = write("est.txt", est);
  }
  fs::path dir_;
};

const char* const kStatKeys[] = {"rmse", "mean", "median", "std", "min", "max", "sse", "n", "scale"};

TEST_F(EvalCli, IssueFormJsonOnStdoutMatchesEvoStyle) {
  std::string rp, ep;
  writeScaledPair(&rp, &ep);
  // the issue's form: --gt/--est, default alignment sim3, --json alone prints only the object
  const nlohmann::json j = runJson("eval --gt " + rp + " --est " + ep + " --json");
  ASSERT_TRUE(j.is_object()) << j;
  for (const char* m : {"ape", "rpe"})
    for (const char* k : kStatKeys) EXPECT_TRUE(j[m].contains(k)) << m << "." << k << " missing: " << j;
  // the evo-style form with the file output (old --json FILE and the new --json-file FILE)
  const std::string f1 = (dir_ / "a.json").string(), f2 = (dir_ / "b.json").string();
  ASSERT_EQ(run("eval " + rp + " " + ep + " -a -s --json " + f1).code, 0);
  ASSERT_EQ(run("eval " + rp + " " + ep + " -as --json-file " + f2).code, 0);
  const nlohmann::json e1 = readJson(f1), e2 = readJson(f2);
  for (const char* m : {"ape", "rpe"})
    for (const char* k : {"rmse", "mean", "median", "std", "min", "max", "sse"}) {
      EXPECT_DOUBLE_EQ(j[m][k].get<double>(), e1[m][k].get<double>()) << m << "." << k;
      EXPECT_DOUBLE_EQ(j[m][k].get<double>(), e2[m][k].get<double>()) << m << "." << k;
    }
  EXPECT_EQ(j["ape"]["n"], 40);
  EXPECT_EQ(j["rpe"]["n"], 39);
  EXPECT_EQ(j["ape"]["n"], e1["ape"]["count"]);
  EXPECT_DOUBLE_EQ(j["ape"]["scale"].get<double>(), e1["alignment"]["scale"].get<double>());
  EXPECT_NEAR(j["ape"]["scale"].get<double>(), 2.0, 0.05);
  // positionals and --gt/--est are interchangeable, and an explicit --align sim3 is the default
  const nlohmann::json p = runJson("eval " + rp + " " + ep + " --align sim3 --json");
  EXPECT_DOUBLE_EQ(p["ape"]["rmse"].get<double>(), j["ape"]["rmse"].get<double>());
  // --max-dt is --t-max-diff: with 0.5 s still every pose pairs with its own stamp
  const nlohmann::json d = runJson("eval --gt " + rp + " --est " + ep + " --max-dt 0.5 --json");
  EXPECT_DOUBLE_EQ(d["ape"]["rmse"].get<double>(), j["ape"]["rmse"].get<double>());

  const std::string sd = std::string(DSMLOOP_SHARED_DATA) + "/reference/evo/";
  if (!fs::exists(sd + "freiburg1_xyz-groundtruth.txt")) GTEST_SKIP() << "shared data absent: " << sd;
  // evo_ape tum ... -as: rmse 0.009754581898685104 over 32 poses; evo_rpe tum ... -as: 0.013834917845973996
  const nlohmann::json f = runJson("eval --gt " + sd + "freiburg1_xyz-groundtruth.txt --est " + sd +
                                   "freiburg1_xyz-ORB_kf_mono.txt --align sim3 --json");
  EXPECT_EQ(f["ape"]["n"], 32);
  EXPECT_NEAR(f["ape"]["rmse"].get<double>(), 0.009754581898685104, 1e-12);
  EXPECT_NEAR(f["rpe"]["rmse"].get<double>(), 0.013834917845973996, 1e-12);
}

TEST_F(EvalCli, AlignSe3AndNone) {
  std::string rp, ep;
  writeScaledPair(&rp, &ep);
  const std::string base = "eval --gt " + rp + " --est " + ep + " --json";
  const nlohmann::json sim3 = runJson(base), se3 = runJson(base + " --align se3"),
                       none = runJson(base + " --align none");
  EXPECT_DOUBLE_EQ(se3["ape"]["scale"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(none["ape"]["scale"].get<double>(), 1.0);
  // sim3 removes the factor 2, se3 cannot, none leaves the offset of several metres too
  EXPECT_LT(sim3["ape"]["rmse"].get<double>(), 0.05);
  EXPECT_GT(se3["ape"]["rmse"].get<double>(), 0.3);
  EXPECT_GT(none["ape"]["rmse"].get<double>(), 2.0);
  // the same numbers as evo's -a and as no alignment
  const std::string f1 = (dir_ / "a.json").string(), f2 = (dir_ / "n.json").string();
  ASSERT_EQ(run("eval " + rp + " " + ep + " -a --json-file " + f1).code, 0);
  ASSERT_EQ(run("eval " + rp + " " + ep + " --json-file " + f2).code, 0);
  EXPECT_DOUBLE_EQ(se3["ape"]["rmse"].get<double>(), readJson(f1)["ape"]["rmse"].get<double>());
  EXPECT_DOUBLE_EQ(se3["rpe"]["rmse"].get<double>(), readJson(f1)["rpe"]["rmse"].get<double>());
  EXPECT_DOUBLE_EQ(none["ape"]["rmse"].get<double>(), readJson(f2)["ape"]["rmse"].get<double>());
  // independently: without alignment the APE of pose 0 is |(1, -2, 3) + wobble(0) - 0| = sqrt(14)
  EXPECT_NEAR(none["ape"]["min"].get<double>(), std::sqrt(14.0), 0.5);
}

TEST_F(EvalCli, RpeDeltaInFramesAndMetres) {
  // positions 0.125 m apart along x (exact in binary): 0.5 m of path is 4 frames
  std::string ref, est;
  for (int i = 0; i <= 20; ++i) {
    ref += fmt(i, 0.125 * i, 0, 0);
    est += fmt(i, 0.125 * i, 0.01 * (i % 3), 0.25);
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  const std::string base = "eval --gt " + rp + " --est " + ep + " --align none --json";
  const nlohmann::json m = runJson(base + " --rpe-delta 0.5 --rpe-unit m");
  const nlohmann::json f = runJson(base + " --rpe-delta 4 --rpe-unit frames");
  const nlohmann::json f1 = runJson(base);  // default: 1 frame
  // evo's filter_pairs_by_path on the estimate: the poses where the accumulated path reaches 0.5
  // (then restarting from 0) are joined consecutively; the y wobble makes some steps longer than
  // 0.125, so count them independently
  int reached = 0;
  {
    double path = 0;
    for (int i = 1; i <= 20; ++i) {
      const double dy = 0.01 * (i % 3) - 0.01 * ((i - 1) % 3);
      path += std::sqrt(0.125 * 0.125 + dy * dy);
      if (path >= 0.5) ++reached, path = 0;
    }
  }
  const int pairs = reached - 1;
  EXPECT_EQ(m["rpe"]["n"], pairs) << m;
  EXPECT_EQ(m["rpe"]["delta_unit"], "m");
  EXPECT_EQ(f["rpe"]["n"], 5) << f;  // (0,4) (4,8) (8,12) (12,16) (16,20)
  EXPECT_EQ(f["rpe"]["delta_unit"], "frames");
  EXPECT_EQ(f1["rpe"]["n"], 20);
  // same as evo's --delta 0.5 --delta-unit m
  const std::string jf = (dir_ / "m.json").string();
  ASSERT_EQ(run("eval " + rp + " " + ep + " --delta 0.5 --delta-unit m --json-file " + jf).code, 0);
  const nlohmann::json e = readJson(jf);
  EXPECT_EQ(m["rpe"]["n"], e["rpe"]["count"]);
  EXPECT_DOUBLE_EQ(m["rpe"]["rmse"].get<double>(), e["rpe"]["rmse"].get<double>());
  EXPECT_EQ(run(base + " --rpe-delta 1 --rpe-unit parsecs").code, 2);
  EXPECT_EQ(run(base + " --rpe-unit m --delta-unit f").code, 2);
}

TEST_F(EvalCli, PngPlotIsWritten) {
  std::string rp, ep;
  writeScaledPair(&rp, &ep);
  const std::string png = (dir_ / "x.png").string();
  const RunResult r = run("eval --gt " + rp + " --est " + ep + " --plot " + png);
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream f(png, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(f)), {});
  ASSERT_GT(bytes.size(), 24u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  const auto be32 = [&](size_t o) {
    uint32_t v = 0;
    for (size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(bytes[o + k]);
    return v;
  };
  const uint32_t w = be32(16), h = be32(20);  // IHDR
  EXPECT_GE(w, 1000u);
  EXPECT_LE(w, 4000u);
  EXPECT_GE(h, 700u);
  EXPECT_LE(h, 4000u);
  EXPECT_GT(bytes.size(), 20000u);  // curves, ticks and text, not an empty canvas
  // the SVG form still works; unknown extensions and planes are refused
  EXPECT_EQ(run("eval --gt " + rp + " --est " + ep + " --plot " + (dir_ / "x.svg").string()).code, 0);
  EXPECT_EQ(run("eval --gt " + rp + " --est " + ep + " --plot " + (dir_ / "x.txt").string()).code, 2);
  EXPECT_EQ(run("eval --gt " + rp + " --est " + ep + " --plot " + png + " --plot-plane xw").code, 2);
  EXPECT_EQ(run("eval --gt " + rp + " --est " + ep + " --plot " + png + " --plot-plane xz").code, 0);
}

TEST_F(EvalCli, DatasetFolderAsGroundTruth) {
  const std::string d = std::string(DSMLOOP_SHARED_DATA) + "/desk_checkerboard";
  if (!fs::exists(d + "/groundtruth_tum.txt") || !fs::is_directory(d + "/mav0"))
    GTEST_SKIP() << "shared data absent: " << d;
  // the folder's ground truth (EuRoC layout, expressed for cam0) against its TUM export
  size_t poses = 0;
  {
    std::ifstream f(d + "/groundtruth_tum.txt");
    for (std::string line; std::getline(f, line);) poses += !line.empty() && line[0] != '#';
  }
  const nlohmann::json j = runJson("eval --gt " + d + " --est " + d + "/groundtruth_tum.txt --camera 0 --json");
  EXPECT_EQ(j["ape"]["n"].get<size_t>(), poses);
  EXPECT_LT(j["ape"]["rmse"].get<double>(), 1e-6);
  EXPECT_NEAR(j["ape"]["scale"].get<double>(), 1.0, 1e-6);
  EXPECT_EQ(run("eval --gt " + d + " --est " + d + "/groundtruth_tum.txt --camera 2").code, 2);
  EXPECT_EQ(run("eval --gt " + d + " --est " + d + "/groundtruth_tum.txt --gt-format tum").code, 2);
}

TEST_F(EvalCli, BadAlignValueExitsTwo) {
  std::string rp, ep;
  writeScaledPair(&rp, &ep);
  for (const std::string& args : {"eval --gt " + rp + " --est " + ep + " --align sim4",
                                  "eval --gt " + rp + " --est " + ep + " --align se3 -a",
                                  "eval --gt " + rp,  // no estimate
                                  "eval --gt " + rp + " --est " + (dir_ / "missing.txt").string()}) {
    const RunResult r = run(args);
    EXPECT_EQ(r.code, 2) << args << "\n" << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << args << "\n" << r.out;
  }
  EXPECT_NE(run("eval --gt " + rp + " --est " + ep + " --align sim4").out.find("--align 'sim4'"), std::string::npos);
  EXPECT_NE(run("eval --gt " + rp + " --est " + (dir_ / "missing.txt").string()).out.find("missing.txt"),
            std::string::npos);
}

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

TEST_F(EvalCli, LoopEdgesFromLoopsCsvAreDrawn) {
  std::string ref, est;
  for (int i = 0; i < 15; ++i) {
    ref += fmt(i, std::cos(0.5 * i), std::sin(0.5 * i), 0);
    est += fmt(i, std::cos(0.5 * i), std::sin(0.5 * i), 0.01 * i);
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  // Two accepted loops (poses 13 -> 1, 14 -> 2), one rejected, one whose pose does not exist.
  const std::string loops = write("loops.csv",
      "query_kf,match_kf,query_t_ns,match_t_ns,bow_score,orb_matches,pnp_inliers_query,pnp_inliers_match,"
      "projection_matches,sim3_inliers,mean_residual_px,scale,accepted,reason\n"
      "13,1,13000000000,1000000000,0.2,80,40,40,90,85,0.8,1.0,1,-\n"
      "14,2,14000000000,2000000000,0.2,80,40,40,90,85,0.8,1.0,1,-\n"
      "12,3,12000000000,3000000000,0.1,10,0,0,0,0,0,1.0,0,few_matches\n"
      "99,3,99000000000,3000000000,0.2,80,40,40,90,85,0.8,1.0,1,-\n");
  const std::string svg = (dir_ / "l.svg").string();
  ASSERT_EQ(run("eval " + rp + " " + ep + " -as --plot " + svg + " --loops " + loops).code, 0);
  std::ifstream f(svg);
  const std::string s((std::istreambuf_iterator<char>(f)), {});
  const size_t g = s.find("id=\"loops\"");
  ASSERT_NE(g, std::string::npos);
  size_t lines = 0;
  for (size_t p = s.find("<line", g); p != std::string::npos; p = s.find("<line", p + 1)) ++lines;
  EXPECT_EQ(lines, 2u);
  EXPECT_EQ(run("eval " + rp + " " + ep + " --loops " + loops).code, 2);  // --loops needs --plot
  EXPECT_EQ(run("eval " + rp + " " + ep + " --plot " + svg + " --loops " + write("bad.csv", "a,b\n")).code, 2);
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

TEST_F(EvalCli, PerSegmentAndSilentFailuresFromTheRunsTrackingLog) {
  // 40 frames: 0-19 in segment 0 (the reference shrunk by 2), 20-21 reported lost, 22-39 in
  // segment 1 (shifted by 5 m and scaled by 3: another map); frame 30 is 1 m off.
  std::string ref, est, log =
      "# frame,timestamp_s,tracked,keyframe,ref_keyframe,rmse,inlier_ratio,visible_ratio,flow_t_px,flow_rt_px,rel_gain_a,"
      "hypothesis,explained,segment\n";
  for (int i = 0; i < 40; ++i) {
    const double x = 0.1 * i, y = 0.02 * i * i, z = std::sin(0.3 * i);
    ref += fmt(i, x, y, z);
    char row[200];
    if (i == 20 || i == 21) {
      std::snprintf(row, sizeof row, "%d,%d.0,0,0,-1,,,,,,,none,,\n", i, i);
    } else if (i < 20) {
      est += fmt(i, 0.5 * x, 0.5 * y, 0.5 * z);
      std::snprintf(row, sizeof row, "%d,%d.0,1,0,0,2,0.9,0.9,3,2,0.01,constant_velocity,0.9,0\n", i, i);
    } else {
      est += fmt(i, 3 * x + 5 + (i == 30 ? 3.0 : 0.0), 3 * y, 3 * z);
      std::snprintf(row, sizeof row, "%d,%d.0,1,0,1,2,0.9,0.9,3,2,0.01,constant_velocity,0.9,1\n", i, i);
    }
    log += row;
  }
  const std::string rp = write("ref.txt", ref), ep = write("est.txt", est);
  write("tracking.csv", log);  // beside the estimate: found without --tracking
  const std::string jf = (dir_ / "e.json").string();
  const RunResult r = run("eval " + rp + " " + ep + " -as --per-segment --silent --silent-window 5 --json-file " + jf);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("APE per map segment, each aligned on its own (2 segments, 2 scored)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("silent failures: 2 of 36 frames checked"), std::string::npos) << r.out;
  const nlohmann::json j = readJson(jf);
  ASSERT_EQ(j["per_segment"]["segments"].size(), 2u);
  EXPECT_NEAR(j["per_segment"]["segments"][0]["rmse"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(j["per_segment"]["segments"][0]["scale"].get<double>(), 2.0, 1e-9);
  EXPECT_EQ(j["per_segment"]["segments"][1]["poses"], 18);
  EXPECT_EQ(j["silent_failures"]["failures"], 2);
  EXPECT_DOUBLE_EQ(j["silent_failures"]["frames"][0]["t_s"].get<double>(), 30.0);
  EXPECT_DOUBLE_EQ(j["silent_failures"]["frames"][1]["t_s"].get<double>(), 35.0);
  // The one Sim(3) over both segments is far worse than either segment.
  EXPECT_GT(j["ape"]["rmse"].get<double>(), 10 * j["per_segment"]["weighted_rmse"].get<double>());

  // Without a log beside it: --per-segment says what it needs, --silent counts on one segment.
  fs::create_directories(dir_ / "other");
  const std::string ep2 = (dir_ / "other" / "est.txt").string();
  fs::copy_file(ep, ep2);
  const RunResult miss = run("eval " + rp + " " + ep2 + " -as --per-segment");
  EXPECT_EQ(miss.code, 2) << miss.out;
  EXPECT_NE(miss.out.find("--per-segment needs the run's tracking.csv"), std::string::npos) << miss.out;
  const RunResult one = run("eval " + rp + " " + ep2 + " -as --silent");
  EXPECT_EQ(one.code, 0) << one.out;
  EXPECT_NE(one.out.find("no tracking log: one segment"), std::string::npos) << one.out;
  // --tracking alone, a log of another run, a bad window: one line, exit 2.
  for (const std::string& bad : {std::string(" --tracking ") + (dir_ / "tracking.csv").string(),
                                 " --silent --tracking " + write("short.csv", log.substr(0, log.find("\n20,"))),
                                 std::string(" --silent --silent-window 0")}) {
    const RunResult b = run("eval " + rp + " " + ep + " -as" + bad);
    EXPECT_EQ(b.code, 2) << bad << "\n" << b.out;
    EXPECT_EQ(std::count(b.out.begin(), b.out.end(), '\n'), 1) << bad << "\n" << b.out;
  }
}

}  // namespace
