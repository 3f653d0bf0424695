#pragma once
// The benchmark harness behind `dsmloop bench render|run|report|exec`: renders a suite's synthetic
// sequences, fans the runs out through GNU parallel (or writes a Slurm job array), and makes the
// report. See docs/bench.md.
#include <string>
#include <vector>

namespace dsmloop::bench {

struct SuiteSelection {
  std::string suite;              ///< name (bench/suites/NAME.yaml) or path
  std::string root;               ///< --root DIR ("" : the suite's root)
  std::vector<std::string> only;  ///< --only: sequence names ("" : all)
  std::string binary;             ///< the dsmloop to run ("" : this program)
  std::string source_dir;         ///< where bench/suites/ is (DSMLOOP_SOURCE_DIR)
};

/// `dsmloop bench render`: renders every sequence with a synth block that has no <dir>/.complete.
/// Returns the exit code (1 when a render failed).
int renderSuite(const SuiteSelection& sel);

struct BenchRunOptions {
  SuiteSelection sel;
  std::vector<std::string> presets = {"dsm", "dsm-corner", "dsm-loop"};
  int runs = 1;
  std::vector<std::string> directions = {"fwd"};
  std::vector<std::string> cameras;  ///< empty: the suite's cameras
  int jobs = 2;
  std::string out;
  double timeout_s = 0;  ///< 0: none
  std::string emit;      ///< "" or "slurm"
  std::vector<std::string> methods;  ///< NAME=PATTERN
  std::vector<std::string> run_args;  ///< extra arguments of every `dsmloop run`
  bool rerun_failed = false;
};

/// `dsmloop bench run`. Throws InputError for bad options or suites. Returns the exit code.
int runBench(const BenchRunOptions& o);

/// `dsmloop bench report DIR`: prints the table, writes report.{md,csv,json,html}.
int reportBench(const std::string& dir);

/// `dsmloop bench exec --out RUN_DIR [--timeout S] -- COMMAND...`: the wrapper of one task line:
/// runs COMMAND with its output in RUN_DIR/log.txt, then writes RUN_DIR/status.json.
int execTask(const std::string& run_dir, double timeout_s, const std::vector<std::string>& command);

}  // namespace dsmloop::bench
