// The failure and resume rules of a run, the presets' arguments, task-line quoting.
#include <gtest/gtest.h>
#include <signal.h>

#include "dsmloop/bench/plan.h"
#include "dsmloop/bench/presets.h"
#include "dsmloop/bench/process.h"
#include "dsmloop/bench/runs.h"
#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace {

RunOutputs finished() {
  RunOutputs o;
  o.status.present = o.status.started = true;
  o.status.exit_code = 0;
  o.has_run_json = true;
  o.frames = 100, o.tracked = 80;
  o.initialised_at_end = true;
  o.has_trajectory = true;
  return o;
}

TEST(RunRules, FailureReasons) {
  EXPECT_EQ(failureReason(finished()), "");
  RunOutputs o = finished();
  o.status.present = false;
  EXPECT_EQ(failureReason(o), "not run (no status.json)");
  o = finished(), o.status.signal = SIGSEGV, o.status.exit_code = -1, o.log_tail = "Segmentation fault";
  EXPECT_EQ(failureReason(o), "crashed: SIGSEGV: Segmentation fault");
  o = finished(), o.status.exit_code = 3;
  EXPECT_EQ(failureReason(o), "exit code 3");
  o = finished(), o.status.timed_out = true, o.status.timeout_s = 60, o.status.signal = SIGTERM;
  EXPECT_EQ(failureReason(o), "timed out after 60 s");
  o = finished(), o.has_run_json = false;
  EXPECT_EQ(failureReason(o), "no run.json");
  o = finished(), o.initialised_at_end = false;
  EXPECT_EQ(failureReason(o), "map lost (initialised_at_end false)");
  o.tracked = 0, o.init_failure = "not enough parallax";
  EXPECT_EQ(failureReason(o), "never initialised (not enough parallax)");
  o = finished(), o.has_trajectory = false;
  EXPECT_EQ(failureReason(o), "no trajectory (trajectory.txt missing or empty)");
  o = finished(), o.tracked = 49;
  EXPECT_EQ(failureReason(o), "tracked only 49 of 100 frames (< 50 %)");
  o.tracked = 50;
  EXPECT_EQ(failureReason(o), "");
}

TEST(RunRules, Resume) {
  EXPECT_FALSE(needsRun(finished(), 0, false));
  EXPECT_FALSE(needsRun(finished(), 0, true));
  RunOutputs o = finished();
  o.status.present = false;
  EXPECT_TRUE(needsRun(o, 0, false));
  o = finished(), o.status.signal = SIGSEGV;
  EXPECT_FALSE(needsRun(o, 0, false));  // a crash is a result
  EXPECT_TRUE(needsRun(o, 0, true));    // unless failed runs are asked for again
  o = finished(), o.status.signal = SIGKILL;
  EXPECT_TRUE(needsRun(o, 0, false));  // killed from outside (OOM killer, preemption)
  o = finished(), o.status.interrupted = true;
  EXPECT_TRUE(needsRun(o, 0, false));
  o = finished(), o.status.exit_code = 143;  // `dsmloop run` caught a SIGTERM from outside and wrote what it had
  EXPECT_TRUE(needsRun(o, 0, false));
  o = finished(), o.status.exit_code = 130;  // a Ctrl-C
  EXPECT_TRUE(needsRun(o, 0, false));
  o = finished(), o.status.timed_out = true, o.status.timeout_s = 60, o.status.exit_code = 143;
  EXPECT_FALSE(needsRun(o, 60, false));  // the harness's own timeout: a result
  o = finished(), o.status.timed_out = true, o.status.timeout_s = 60, o.status.signal = SIGTERM;
  EXPECT_FALSE(needsRun(o, 60, false));  // same limit: the same result
  EXPECT_TRUE(needsRun(o, 120, false));  // a longer limit
  EXPECT_TRUE(needsRun(o, 0, false));    // no limit
  o = finished(), o.initialised_at_end = false;
  EXPECT_FALSE(needsRun(o, 0, false));
}

TEST(Presets, TableAndArguments) {
  ASSERT_EQ(presets().size(), 3u);
  EXPECT_EQ(std::string(presets()[0].name), "dsm");
  const Preset& loop = findPreset("dsm-loop");
  EXPECT_FALSE(presetAvailable(loop, false));
  EXPECT_EQ(presetUnavailableReason(loop, false), "this dsmloop binary has no loop closure (run --loop)");
  EXPECT_TRUE(presetAvailable(loop, true));
  EXPECT_TRUE(presetAvailable(findPreset("dsm"), false));
  EXPECT_EQ(presetRunArgs(findPreset("dsm"), false), (std::vector<std::string>{"--corners", "off"}));
  EXPECT_EQ(presetRunArgs(findPreset("dsm-corner"), true), (std::vector<std::string>{"--corners", "on", "--loop", "off"}));
  EXPECT_EQ(presetRunArgs(loop, true), (std::vector<std::string>{"--corners", "on", "--loop", "on"}));
  EXPECT_THROW(findPreset("orb"), InputError);
  EXPECT_TRUE(helpHasLoopOption("  --corners TEXT\n  --loop TEXT  loop closure on|off\n"));
  EXPECT_FALSE(helpHasLoopOption("  --corners TEXT\n  --loop-rate X\n  closes loops\n"));
}

TEST(Plan, PatternsAndMethodSpecs) {
  const RunKey k{"orb", "MH_01", "right", "bwd", 3};
  EXPECT_EQ(expandPattern("r/{seq}_{camera}_{dir}_{run}.txt", k), "r/MH_01_right_bwd_3.txt");
  EXPECT_EQ(runSubdir(k), "runs/orb/MH_01/right-bwd-3");
  const PlanMethod m = parseMethodSpec("orbslam3=results/{seq}.txt");
  EXPECT_EQ(m.name, "orbslam3");
  EXPECT_EQ(m.pattern, "results/{seq}.txt");
  EXPECT_FALSE(m.preset());
  EXPECT_THROW(parseMethodSpec("orbslam3"), InputError);
  EXPECT_THROW(parseMethodSpec("=x"), InputError);
}

TEST(Process, ShellQuoting) {
  EXPECT_EQ(shellQuote("/a/b-c.txt"), "/a/b-c.txt");
  EXPECT_EQ(shellQuote("a b"), "'a b'");
  EXPECT_EQ(shellQuote("it's"), "'it'\\''s'");
  EXPECT_EQ(shellQuote(""), "''");
  EXPECT_EQ(shellLine({"x", "$HOME"}), "x '$HOME'");
  EXPECT_EQ(signalName(SIGSEGV), "SIGSEGV");
}

TEST(Process, TimeoutKillsTheGroup) {
  ProcessSpec spec;
  spec.argv = {"sh", "-c", "sleep 20; true"};
  spec.timeout_s = 0.3;
  spec.own_group = true;
  const ProcessResult r = runProcess(spec);
  EXPECT_TRUE(r.started);
  EXPECT_TRUE(r.timed_out);
  EXPECT_EQ(r.signal, SIGTERM);
  EXPECT_LT(r.wall_s, 5.0);
  ProcessSpec none;
  none.argv = {"/no/such/program"};
  const ProcessResult missing = runProcess(none);
  EXPECT_FALSE(missing.started);
  EXPECT_NE(missing.error.find("cannot execute"), std::string::npos);
}

}  // namespace
}  // namespace dsmloop::bench
