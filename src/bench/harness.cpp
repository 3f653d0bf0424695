// dsmloop bench run / report / exec: plans the runs, writes the task list, fans it out through
// GNU parallel (or a Slurm job array), follows the status files, makes the report.
#include "dsmloop/bench/harness.h"

#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "dsmloop/bench/plan.h"
#include "dsmloop/bench/presets.h"
#include "dsmloop/bench/process.h"
#include "dsmloop/bench/suite.h"
#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

namespace {

struct PendingRun {
  RunKey key;
  std::string dir;
};

void checkMembers(const std::vector<std::string>& values, const std::vector<std::string>& allowed, const std::string& option) {
  for (const std::string& v : values)
    if (std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      throw InputError(option + " '" + v + "': expected one of " + list);
    }
  if (values.empty()) throw InputError(option + ": empty list");
}

std::string duration(double s) {
  if (s < 90) return fmt::format("{:.0f} s", s);
  if (s < 5400) return fmt::format("{:.0f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

/// The methods of the plan: available presets, then the other methods. Prints the skipped ones.
void addMethods(const BenchRunOptions& o, bool run_has_loop, BenchPlan& plan) {
  for (const std::string& name : o.presets) {
    const Preset& p = findPreset(name);
    if (!presetAvailable(p, run_has_loop)) {
      const std::string why = fmt::format("{}: {}; skipped", p.name, presetUnavailableReason(p, run_has_loop));
      std::printf("%s\n", why.c_str());
      plan.skipped.push_back(why);
      continue;
    }
    plan.methods.push_back({p.name, "", p.loop_closure});
  }
  for (const std::string& spec : o.methods) plan.methods.push_back(parseMethodSpec(spec));
  for (size_t i = 0; i < plan.methods.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      if (plan.methods[i].name == plan.methods[j].name) throw InputError("method '" + plan.methods[i].name + "' given twice");
  if (plan.methods.empty()) throw InputError("bench run: no method to run (all presets skipped and no --method)");
}

std::string taskLine(const std::string& self, const std::string& binary, const PendingRun& r, const PlanSequence& seq,
                     const BenchRunOptions& o, bool run_has_loop) {
  std::vector<std::string> a = {self, "bench", "exec", "--out", r.dir};
  if (o.timeout_s > 0) a.insert(a.end(), {"--timeout", fmt::format("{}", o.timeout_s)});
  a.insert(a.end(), {"--", binary, "run", seq.dataset, "--out", r.dir, "--no-progress", "--camera",
                     std::to_string(cameraIndex(r.key.camera))});
  if (r.key.dir == "bwd") a.push_back("--reverse");
  a.insert(a.end(), {"--seed", std::to_string(r.key.run)});
  for (const std::string& x : presetRunArgs(findPreset(r.key.method), run_has_loop)) a.push_back(x);
  for (const std::string& x : o.run_args) a.push_back(x);
  return shellLine(a);
}

std::string slurmScript(const std::string& tasks, size_t n, const BenchRunOptions& o) {
  std::string s = "#!/bin/bash\n# dsmloop bench run --emit slurm: one array task per line of " + tasks + "\n";
  s += "#SBATCH --job-name=dsmloop-bench\n";
  s += fmt::format("#SBATCH --array=1-{}\n#SBATCH --cpus-per-task=2\n", n);
  if (o.timeout_s > 0) s += fmt::format("#SBATCH --time={}\n", static_cast<int>(std::ceil(o.timeout_s / 60.0)) + 5);
  s += "#SBATCH --output=" + (fs::path(tasks).parent_path() / "slurm-%A_%a.out").string() + "\n";
  s += "set -euo pipefail\n";
  s += "line=$(sed -n \"${SLURM_ARRAY_TASK_ID}p\" " + shellQuote(tasks) + ")\n";
  s += "exec bash -c \"$line\"\n";
  return s;
}

/// Counts the pending runs that have a status.json now, and the failed ones among them.
std::pair<size_t, size_t> countFinished(const std::vector<PendingRun>& pending) {
  size_t done = 0, failed = 0;
  for (const PendingRun& r : pending) {
    const RunOutputs out = readRunOutputs(r.dir);
    if (!out.status.present) continue;
    ++done;
    failed += !failureReason(out).empty();
  }
  return {done, failed};
}

int runParallel(const std::vector<PendingRun>& pending, const std::string& tasks, const std::string& out, int jobs) {
  const bool tty = ::isatty(STDOUT_FILENO);
  const auto t0 = std::chrono::steady_clock::now();
  auto last_print = t0;
  const auto line = [&](size_t done, size_t failed) {
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::string eta = done ? ", about " + duration(el / static_cast<double>(done) * static_cast<double>(pending.size() - done)) + " left" : "";
    if (done == pending.size()) eta = "";
    std::printf("runs %zu/%zu done, %zu failed, %s elapsed%s\n", done, pending.size(), failed, duration(el).c_str(), eta.c_str());
    std::fflush(stdout);
  };
  ProcessSpec spec;
  spec.argv = {"parallel", "--will-cite", "--jobs", std::to_string(jobs), "--joblog", (fs::path(out) / "tasks" / "joblog.txt").string(),
               "--arg-file", tasks};
  spec.output_path = (fs::path(out) / "tasks" / "parallel.log").string();
  spec.poll_s = 1.0;
  spec.poll = [&] {
    if (!tty || std::chrono::steady_clock::now() - last_print < std::chrono::seconds(5)) return;
    last_print = std::chrono::steady_clock::now();
    const auto [done, failed] = countFinished(pending);
    line(done, failed);
  };
  const ProcessResult p = runProcess(spec);
  if (!p.started) throw InputError("GNU parallel: " + p.error + " (install it: apt-get install parallel)");
  const auto [done, failed] = countFinished(pending);
  line(done, failed);
  if (p.signal) std::printf("parallel ended by %s\n", signalName(p.signal).c_str());
  return done == pending.size() ? 0 : 1;
}

void printReportSummary(const BenchReport& rep, const std::string& dir) {
  std::string s;
  for (const auto& row : summaryTable(rep)) {
    for (size_t i = 0; i < row.size(); ++i) s += (i ? "  " : "") + row[i];
    s += "\n";
  }
  size_t failed = 0;
  for (const RunRecord& r : rep.runs) failed += !r.ok;
  s += fmt::format("{} runs, {} failed; report: {}/report.md, .csv, .json, .html\n", rep.runs.size(), failed, dir);
  std::fputs(s.c_str(), stdout);
  std::fflush(stdout);
}

// The one signal flag of `bench exec` (a signal handler can reach nothing else).
volatile std::sig_atomic_t g_stop_requested = 0;
void onStopSignal(int) { g_stop_requested = 1; }

}  // namespace

int runBench(const BenchRunOptions& o) {
  if (o.runs < 1) throw InputError(fmt::format("--runs {}: must be >= 1", o.runs));
  if (o.jobs < 1) throw InputError(fmt::format("--jobs {}: must be >= 1", o.jobs));
  if (o.timeout_s < 0) throw InputError("--timeout: must be >= 0");
  if (!o.emit.empty() && o.emit != "slurm") throw InputError("--emit '" + o.emit + "': expected slurm");
  checkMembers(o.directions, {"fwd", "bwd"}, "--directions");

  SuiteVariables vars = defaultSuiteVariables(o.sel.source_dir);
  vars.root_override = o.sel.root;
  const Suite suite = loadSuite(findSuiteFile(o.sel.suite, o.sel.source_dir), vars);
  if (o.out.empty()) throw InputError("bench run: --out DIR is required");
  BenchPlan plan;
  plan.title = "dsmloop bench: " + suite.name;
  plan.suite_file = suite.file;
  plan.cameras = o.cameras.empty() ? suite.cameras : o.cameras;
  checkMembers(plan.cameras, suite.cameras, "--cameras");
  plan.directions = o.directions;
  plan.runs = o.runs;
  for (const SuiteSequence& q : selectSequences(suite, o.sel.only))
    plan.sequences.push_back({q.name, fs::absolute(q.path).lexically_normal().string(),
                              q.groundtruth.empty() ? "" : fs::absolute(q.groundtruth).lexically_normal().string()});

  const std::string self = selfExecutable();
  const std::string binary = o.sel.binary.empty() ? self : fs::absolute(o.sel.binary).string();
  if (::access(binary.c_str(), X_OK) != 0) throw InputError(binary, "--binary: not an executable program");
  const bool run_has_loop = helpHasLoopOption(captureOutput({binary, "run", "--help"}));
  addMethods(o, run_has_loop, plan);
  const std::string out = fs::absolute(o.out).lexically_normal().string();
  writePlan(out, plan);

  // the runs still to do (the resume rule: runs.h needsRun)
  std::vector<PendingRun> pending;
  size_t total = 0;
  for (const PlanMethod& m : plan.methods) {
    if (!m.preset()) continue;
    for (const RunKey& k : planRuns(plan, m)) {
      ++total;
      const std::string dir = (fs::path(out) / runSubdir(k)).string();
      if (!needsRun(readRunOutputs(dir), o.timeout_s, o.rerun_failed)) continue;
      std::error_code ec;
      for (const char* f : {"status.json", "eval.json"}) fs::remove(fs::path(dir) / f, ec);
      fs::create_directories(dir);
      pending.push_back({k, dir});
    }
  }
  const fs::path task_dir = fs::path(out) / "tasks";
  fs::create_directories(task_dir);
  const std::string tasks = (task_dir / "tasks.txt").string();
  {
    std::ofstream f(tasks, std::ios::trunc);
    for (const PendingRun& r : pending) {
      const auto seq = std::find_if(plan.sequences.begin(), plan.sequences.end(), [&](const PlanSequence& s) { return s.name == r.key.seq; });
      f << taskLine(self, binary, r, *seq, o, run_has_loop) << "\n";
    }
    if (!f) throw InputError(tasks, "cannot write");
  }
  std::printf("%zu runs planned, %zu already finished, %zu to run%s\n", total, total - pending.size(), pending.size(),
              run_has_loop ? "" : " (this dsmloop run has no --loop option)");
  std::fflush(stdout);

  if (o.emit == "slurm") {
    const std::string script = (task_dir / "slurm.sh").string();
    if (pending.empty()) {
      std::printf("nothing to submit; the report: dsmloop bench report %s\n", out.c_str());
      return 0;
    }
    std::ofstream(script) << slurmScript(tasks, pending.size(), o);
    fs::permissions(script, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add);
    std::printf("wrote %s (job array of %zu tasks, one line of %s each)\nsubmit it with:  sbatch %s\n"
                "when the jobs are done:  dsmloop bench report %s   (a second `bench run` skips the finished runs)\n",
                script.c_str(), pending.size(), tasks.c_str(), script.c_str(), out.c_str());
    return 0;
  }
  int rc = 0;
  if (!pending.empty()) rc = runParallel(pending, tasks, out, o.jobs);
  printReportSummary(writeReport(out), out);
  return rc;
}

int reportBench(const std::string& dir) {
  printReportSummary(writeReport(dir), dir);
  return 0;
}

int execTask(const std::string& run_dir, double timeout_s, const std::vector<std::string>& command) {
  if (command.empty()) throw InputError("bench exec: no command after --");
  fs::create_directories(run_dir);
  struct sigaction sa {};
  sa.sa_handler = onStopSignal;
  for (int s : {SIGINT, SIGTERM, SIGHUP}) ::sigaction(s, &sa, nullptr);
  ProcessSpec spec;
  spec.argv = command;
  spec.output_path = (fs::path(run_dir) / "log.txt").string();
  spec.timeout_s = timeout_s;
  spec.own_group = true;
  spec.stop = &g_stop_requested;
  const ProcessResult p = runProcess(spec);
  writeRunStatus(run_dir, p, timeout_s, g_stop_requested != 0, shellLine(command));
  return p.started ? 0 : 1;
}

}  // namespace dsmloop::bench
