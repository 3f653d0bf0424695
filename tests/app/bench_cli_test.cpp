// `dsmloop bench run / report` through the built program, with a fake dsmloop (a shell script
// written here) over a tiny fabricated suite: resume, crashes, timeouts, other methods, bad suites.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cli_runner.h"

namespace {
namespace fs = std::filesystem;
using dsmloop::testing::runDsmloop;
using dsmloop::testing::slurpFile;

void writeFile(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << s;
}

size_t lineCount(const fs::path& p) {
  const std::string s = slurpFile(p);
  return static_cast<size_t>(std::count(s.begin(), s.end(), '\n'));
}

class BenchCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("dsmloop_bench_cli_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // a TUM ground truth: 60 poses on a curve
    std::string gt;
    for (int i = 0; i < 60; ++i)
      gt += std::to_string(10.0 + 0.05 * i) + " " + std::to_string(std::cos(0.1 * i)) + " " + std::to_string(std::sin(0.1 * i)) +
            " " + std::to_string(0.02 * i) + " 0 0 0 1\n";
    writeFile(dir_ / "gt.txt", gt);
    // The fake dsmloop: `run --help`, and `run DATASET --out DIR ...`: counts its calls, ends
    // with SIGSEGV on "crash", exit code 3 on "exit3", sleeps on "slow"; otherwise writes the
    // ground truth as its trajectory and a run.json.
    writeFile(dir_ / "fake.sh", R"(#!/bin/bash
if [ "$2" = "--help" ]; then echo "  --corners TEXT"; exit 0; fi
here=$(dirname "$0"); out=""; prev=""
for a in "$@"; do [ "$prev" = "--out" ] && out="$a"; prev="$a"; done
echo "$*" >> "$here/calls.txt"
case "$2" in
  *crash) echo "about to crash"; kill -SEGV $$ ;;
  *exit3) echo "fake: cannot go on" >&2; exit 3 ;;
  *slow) sleep 30 ;;
esac
cp "$here/gt.txt" "$out/trajectory.txt"
echo '{"frames": 60, "frames_tracked": 58, "keyframes": 7, "lost": 0, "initialised_at_end": true, "fps": 40.0}' > "$out/run.json"
)");
    fs::permissions(dir_ / "fake.sh", fs::perms::owner_all);
    writeFile(dir_ / "suite.yaml", "name: tiny\nroot: " + (dir_ / "data").string() +
                                       "\ncameras: [left]\nsequences:\n"
                                       "  - {name: good, groundtruth: " + (dir_ / "gt.txt").string() + "}\n"
                                       "  - {name: crash, groundtruth: " + (dir_ / "gt.txt").string() + "}\n"
                                       "  - {name: exit3, groundtruth: " + (dir_ / "gt.txt").string() + "}\n");
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string benchRun(const std::string& extra, const std::string& presets_runs = "--presets dsm,dsm-loop --runs 2") {
    return "bench run " + (dir_ / "suite.yaml").string() + " --binary " + (dir_ / "fake.sh").string() + " --out " +
           (dir_ / "out").string() + " " + presets_runs + " --directions fwd --jobs 2 " + extra;
  }
  nlohmann::json reportJson() { return nlohmann::json::parse(slurpFile(dir_ / "out" / "report.json")); }

  fs::path dir_;
};

TEST_F(BenchCli, RunsResumesAndReportsFailures) {
  const auto r = runDsmloop(benchRun(""));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("dsm-loop: this dsmloop binary has no loop closure (run --loop); skipped"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("6 runs planned, 0 already finished, 6 to run"), std::string::npos) << r.out;
  EXPECT_EQ(lineCount(dir_ / "calls.txt"), 6u);
  // the preset's arguments reach `dsmloop run`
  EXPECT_NE(slurpFile(dir_ / "calls.txt").find("--no-progress --camera 0 --seed 2 --corners off"), std::string::npos);

  const nlohmann::json j = reportJson();
  ASSERT_EQ(j["runs"].size(), 6u);  // every planned run is in the report, failed or not
  size_t ok = 0;
  for (const auto& run : j["runs"]) {
    const std::string seq = run["seq"];
    EXPECT_EQ(run["ok"], seq == "good") << run.dump();
    if (seq == "good") {
      ++ok;
      EXPECT_LT(run["ape"].get<double>(), 1e-6);  // the fake's trajectory is the ground truth
      EXPECT_EQ(run["tracked"], 58);
    }
    if (seq == "crash") {
      EXPECT_EQ(run["reason"], "crashed: SIGSEGV: about to crash") << run.dump();
    }
    if (seq == "exit3") {
      EXPECT_EQ(run["reason"], "exit code 3: fake: cannot go on") << run.dump();
    }
  }
  EXPECT_EQ(ok, 2u);
  EXPECT_EQ(j["rows"][1]["methods"]["dsm"]["failures"], 2);
  const std::string md = slurpFile(dir_ / "out" / "report.md");
  EXPECT_NE(md.find("| crash | left | fail (2) |"), std::string::npos) << md;
  EXPECT_NE(md.find("| dsm | exit3 | left | fwd | 1 | exit code 3: fake: cannot go on |"), std::string::npos) << md;
  EXPECT_TRUE(fs::exists(dir_ / "out" / "runs/dsm/good/left-fwd-1/eval.json"));
  EXPECT_TRUE(fs::exists(dir_ / "out" / "report.html"));
  EXPECT_TRUE(fs::exists(dir_ / "out" / "report.csv"));

  // a second call runs nothing new: finished runs and crashes stand
  const auto again = runDsmloop(benchRun(""));
  ASSERT_EQ(again.code, 0) << again.out;
  EXPECT_NE(again.out.find("6 runs planned, 6 already finished, 0 to run"), std::string::npos) << again.out;
  EXPECT_EQ(lineCount(dir_ / "calls.txt"), 6u);

  // a lost run folder is run again, and only that one
  fs::remove(dir_ / "out" / "runs/dsm/good/left-fwd-2/status.json");
  ASSERT_EQ(runDsmloop(benchRun("")).code, 0);
  EXPECT_EQ(lineCount(dir_ / "calls.txt"), 7u);

  // --rerun-failed runs the 4 failed ones again
  ASSERT_EQ(runDsmloop(benchRun("--rerun-failed")).code, 0);
  EXPECT_EQ(lineCount(dir_ / "calls.txt"), 11u);

  // bench report re-makes the report from the folders alone
  fs::remove(dir_ / "out" / "report.json");
  const auto rep = runDsmloop("bench report " + (dir_ / "out").string());
  ASSERT_EQ(rep.code, 0) << rep.out;
  EXPECT_EQ(reportJson()["runs"].size(), 6u);
}

TEST_F(BenchCli, TimeoutIsAFailure) {
  writeFile(dir_ / "suite.yaml", "sequences:\n  - {name: slow, groundtruth: " + (dir_ / "gt.txt").string() + "}\n");
  const auto r = runDsmloop(benchRun("--timeout 0.5", "--presets dsm --runs 1"));
  ASSERT_EQ(r.code, 0) << r.out;
  const nlohmann::json j = reportJson();
  ASSERT_EQ(j["runs"].size(), 1u);
  EXPECT_FALSE(j["runs"][0]["ok"].get<bool>());
  EXPECT_EQ(j["runs"][0]["reason"], "timed out after 0.5 s") << j["runs"][0].dump();
  EXPECT_LT(j["runs"][0]["wall_s"].get<double>(), 10.0);
}

TEST_F(BenchCli, OtherMethodsAndSlurm) {
  // another system's trajectories: present for "good" only
  writeFile(dir_ / "orb" / "good_left_fwd_1.txt", slurpFile(dir_ / "gt.txt"));
  const std::string pattern = (dir_ / "orb" / "{seq}_{camera}_{dir}_{run}.txt").string();
  const auto r = runDsmloop(benchRun("--emit slurm --method orb=" + pattern));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("sbatch " + (dir_ / "out/tasks/slurm.sh").string()), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ / "calls.txt"));  // nothing ran
  const std::string script = slurpFile(dir_ / "out/tasks/slurm.sh");
  EXPECT_NE(script.find("#SBATCH --array=1-6"), std::string::npos) << script;
  EXPECT_NE(script.find("${SLURM_ARRAY_TASK_ID}p"), std::string::npos) << script;
  EXPECT_EQ(lineCount(dir_ / "out/tasks/tasks.txt"), 6u);

  // the report before any run: every preset run "not run", orb from its files
  ASSERT_EQ(runDsmloop("bench report " + (dir_ / "out").string()).code, 0);
  size_t orb_ok = 0, not_run = 0;
  const nlohmann::json j = reportJson();
  for (const auto& run : j["runs"]) {
    if (run["method"] == "orb") {
      orb_ok += run["ok"].get<bool>();
      if (!run["ok"].get<bool>()) {
        EXPECT_EQ(run["reason"].get<std::string>().rfind("no trajectory", 0), 0u) << run.dump();
      }
    } else {
      not_run += run["reason"] == "not run (no status.json)";
    }
  }
  EXPECT_EQ(orb_ok, 1u);
  EXPECT_EQ(not_run, 6u);
}

TEST_F(BenchCli, BadSuitesAreInputErrors) {
  writeFile(dir_ / "bad.yaml", "name: x\nsequences:\n  - {name: a, colour: red}\n");
  const auto r = runDsmloop("bench run " + (dir_ / "bad.yaml").string() + " --out " + (dir_ / "o").string(), false);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find((dir_ / "bad.yaml").string() + ": unknown key 'sequences[0].colour'"), std::string::npos) << r.err;
  writeFile(dir_ / "none.yaml", "name: x\n");
  const auto n = runDsmloop("bench render " + (dir_ / "none.yaml").string(), false);
  EXPECT_EQ(n.code, 2);
  EXPECT_NE(n.err.find("none.yaml: no 'sequences' list"), std::string::npos) << n.err;
  const auto u = runDsmloop("bench run no-such-suite --out x", false);
  EXPECT_EQ(u.code, 2);
  EXPECT_NE(u.err.find("suite 'no-such-suite' not found"), std::string::npos) << u.err;
}

}  // namespace
