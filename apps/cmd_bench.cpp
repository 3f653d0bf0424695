// dsmloop bench render|run|report|exec: the benchmark harness (docs/bench.md). `dsmloop bench
// SUITE ...` is short for `dsmloop bench run SUITE ...`.
#include <memory>
#include <string>
#include <vector>

#include "commands.h"
#include "dsmloop/bench/harness.h"
#include "dsmloop/util/error.h"

namespace dsmloop::app {
namespace {

void addSelectionOptions(CLI::App* cmd, bench::SuiteSelection& sel) {
  cmd->add_option("suite", sel.suite, "suite name (bench/suites/NAME.yaml) or a suite file");
  cmd->add_option("--root", sel.root, "folder holding the suite's sequences (overrides the suite's root)");
  cmd->add_option("--only", sel.only, "only these sequences (comma-separated)")->delimiter(',');
  cmd->add_option("--binary", sel.binary, "the dsmloop program to run (default: this one)");
}

void addRunOptions(CLI::App* cmd, bench::BenchRunOptions& o) {
  addSelectionOptions(cmd, o.sel);
  cmd->add_option("--presets", o.presets, "presets to run: dsm, dsm-corner, dsm-loop (comma-separated)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--runs", o.runs, "runs per sequence, camera and direction (seeds 1..N)")->capture_default_str();
  cmd->add_option("--directions", o.directions, "fwd, bwd (comma-separated)")->delimiter(',')->capture_default_str();
  cmd->add_option("--cameras", o.cameras, "left, right (comma-separated; default: the suite's cameras)")->delimiter(',');
  cmd->add_option("--jobs", o.jobs, "runs at the same time (GNU parallel --jobs)")->capture_default_str();
  cmd->add_option("--out", o.out, "output folder (runs/, tasks/, bench.json, report.*)");
  cmd->add_option("--timeout", o.timeout_s, "seconds per run before it is killed and counted as failed (0: none)")
      ->capture_default_str();
  cmd->add_option("--emit", o.emit, "slurm: write a Slurm job-array script instead of running");
  cmd->add_option("--method", o.methods,
                  "another method's trajectories: NAME=PATTERN with {seq} {camera} {dir} {run} (repeatable)");
  cmd->add_flag("--rerun-failed", o.rerun_failed, "also run again the runs that failed (not only unfinished ones)");
  cmd->add_option("run_args", o.run_args, "after --: extra arguments of every `dsmloop run`");
}

void requireSuite(const bench::SuiteSelection& sel, const char* what) {
  if (sel.suite.empty()) throw InputError(std::string("bench ") + what + ": a SUITE (name or file) is required");
}

const bool registered = registerCommand("bench", [](CLI::App& root, int& exit_code) {
  CLI::App* bench_cmd = root.add_subcommand(
      "bench",
      "Benchmark harness: render a suite's synthetic sequences, run presets N times forwards/backwards on each "
      "camera (GNU parallel or Slurm), and report median APE, failures and improvements (docs/bench.md).\n"
      "  dsmloop bench render SUITE\n"
      "  dsmloop bench run SUITE --presets dsm,dsm-corner --runs 5 --directions fwd,bwd --jobs 2 --out DIR\n"
      "  dsmloop bench report DIR\n"
      "  dsmloop bench SUITE ...   (short for bench run SUITE ...)");
  const std::string source_dir = DSMLOOP_SOURCE_DIR;

  auto short_form = std::make_shared<bench::BenchRunOptions>();
  short_form->sel.source_dir = source_dir;
  addRunOptions(bench_cmd, *short_form);

  auto render = std::make_shared<bench::SuiteSelection>();
  render->source_dir = source_dir;
  CLI::App* render_cmd = bench_cmd->add_subcommand("render", "Render the suite's sequences that have a synth block (resumable)");
  addSelectionOptions(render_cmd, *render);
  render_cmd->callback([render, &exit_code] {
    requireSuite(*render, "render");
    exit_code = bench::renderSuite(*render);
  });

  auto run = std::make_shared<bench::BenchRunOptions>();
  run->sel.source_dir = source_dir;
  CLI::App* run_cmd = bench_cmd->add_subcommand("run", "Run the presets over the suite and write the report (resumable)");
  addRunOptions(run_cmd, *run);
  run_cmd->callback([run, &exit_code] {
    requireSuite(run->sel, "run");
    exit_code = bench::runBench(*run);
  });

  auto report_dir = std::make_shared<std::string>();
  CLI::App* report_cmd = bench_cmd->add_subcommand("report", "Re-make report.{md,csv,json,html} from a bench folder's runs");
  report_cmd->add_option("dir", *report_dir, "the --out folder of `dsmloop bench run`")->required();
  report_cmd->callback([report_dir, &exit_code] { exit_code = bench::reportBench(*report_dir); });

  struct ExecArgs {
    std::string out;
    double timeout_s = 0;
    std::vector<std::string> command;
  };
  auto exec = std::make_shared<ExecArgs>();
  CLI::App* exec_cmd = bench_cmd->add_subcommand(
      "exec", "(used by the task lines) run COMMAND with its output in DIR/log.txt, then write DIR/status.json");
  exec_cmd->add_option("--out", exec->out, "the run's folder")->required();
  exec_cmd->add_option("--timeout", exec->timeout_s, "kill the command's process group after S seconds (0: none)");
  exec_cmd->add_option("command", exec->command, "after --: the command");
  exec_cmd->callback([exec, &exit_code] { exit_code = bench::execTask(exec->out, exec->timeout_s, exec->command); });

  bench_cmd->callback([bench_cmd, short_form, &exit_code] {
    if (!bench_cmd->get_subcommands().empty()) return;  // a subcommand did the work
    if (short_form->sel.suite.empty())
      throw InputError("bench: give a subcommand (render, run, report) or a SUITE (see dsmloop bench --help)");
    exit_code = bench::runBench(*short_form);
  });
});

}  // namespace
}  // namespace dsmloop::app
