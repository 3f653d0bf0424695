#pragma once
// The plan of a benchmark (bench.json in its output folder): which sequences, cameras,
// directions, repetitions and methods. `bench run` writes it; `bench report` re-reads it and the
// run folders, so the report can be re-made at any time (also after Slurm jobs).
#include <string>
#include <vector>

#include "dsmloop/bench/report.h"
#include "dsmloop/bench/runs.h"

namespace dsmloop::bench {

struct PlanSequence {
  std::string name, dataset, groundtruth;  ///< groundtruth "" : the dataset's own, per camera
};

struct PlanMethod {
  std::string name;
  std::string pattern;  ///< other methods: trajectory file pattern with {seq} {camera} {dir} {run}; "" for presets
  bool loops = false;   ///< a loop-closure preset (the report shows its mean number of loops)
  bool preset() const { return pattern.empty(); }
};

struct BenchPlan {
  std::string title, suite_file;
  std::vector<PlanSequence> sequences;
  std::vector<std::string> cameras, directions;
  int runs = 1;
  std::vector<PlanMethod> methods;
  std::vector<std::string> skipped;  ///< "dsm-loop: loop closure is not implemented yet"
};

/// Writes <dir>/bench.json. Throws InputError on I/O failure.
void writePlan(const std::string& dir, const BenchPlan& plan);
/// Reads <dir>/bench.json. Throws InputError naming the file.
BenchPlan readPlan(const std::string& dir);

/// Every run of one method in the plan, in order: sequence, camera, direction, repetition.
std::vector<RunKey> planRuns(const BenchPlan& plan, const PlanMethod& method);

/// "--method NAME=PATTERN" -> a method. Throws InputError for a malformed one.
PlanMethod parseMethodSpec(const std::string& spec);
/// A pattern with {seq}, {camera}, {dir}, {run} replaced.
std::string expandPattern(const std::string& pattern, const RunKey& k);

/// The records of every planned run: presets from their folders (eval.json is written next to
/// each run), other methods from their files.
std::vector<RunRecord> collectRecords(const BenchPlan& plan, const std::string& dir);
/// The report of a bench folder; writes report.md, .csv, .json, .html there and returns it.
BenchReport writeReport(const std::string& dir);

}  // namespace dsmloop::bench
