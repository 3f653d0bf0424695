#pragma once
// The benchmark report as pure functions: run records in, tables and pages out (Markdown, CSV,
// JSON, a self-contained HTML page with SVG plots). No files and no processes here, so every
// number can be checked by a unit test. See docs/bench.md.
#include <array>
#include <limits>
#include <string>
#include <vector>

namespace dsmloop::bench {

/// One run of one method on one sequence, camera, direction and repetition.
struct RunRecord {
  std::string method, seq, camera, dir;  ///< camera left|right, dir fwd|bwd
  int run = 0;                           ///< 1..N
  bool ok = false;
  std::string reason;  ///< why it failed ("" when ok)
  double ape = std::numeric_limits<double>::quiet_NaN();  ///< APE RMSE after Sim(3) alignment [m]
  long frames = -1, tracked = -1, keyframes = -1;         ///< from run.json (-1: unknown)
  long loops = 0;                                          ///< run.json loops.accepted (0 when absent)
  double fps = std::numeric_limits<double>::quiet_NaN();
  double wall_s = std::numeric_limits<double>::quiet_NaN();
  std::string trajectory;  ///< the estimate's file (for the top-view plots)
  /// Silent failures (docs/eval.md): frames wrong over 10 frames while no loss was reported, and
  /// the frames checked (-1: not counted, e.g. a failed run); per-segment APE (each map segment
  /// aligned on its own, frame-weighted) and the segment count (-1 / NaN: unknown).
  long silent = -1, silent_checked = -1, segments = -1;
  double ape_per_segment = std::numeric_limits<double>::quiet_NaN();
};

struct MethodInfo {
  std::string name;
  bool loops = false;  ///< report the mean number of loops (loop-closure presets)
};

/// One method on one sequence and camera (or the mean row).
struct ReportCell {
  size_t runs = 0, failures = 0;
  bool has_median = false;
  double median = 0;           ///< median APE of the successful runs, both directions pooled
  bool has_improvement = false;
  double improvement_pct = 0;  ///< 100 (m_first - m) / m_first: positive = lower error than the first method
  bool has_loops = false;
  double loops_mean = 0;       ///< mean loops.accepted over the successful runs
  std::vector<double> apes;    ///< APE of the successful runs (sorted)
  int median_run = -1;         ///< index into BenchReport::runs of the median run (lower middle), -1 none
  long silent = 0;             ///< silent failures summed over the successful runs that counted them
  size_t silent_runs = 0;      ///< of those runs, the ones with at least one
  size_t silent_counted = 0;   ///< successful runs with a count
};

struct ReportRow {
  std::string seq, camera;
  std::vector<ReportCell> cells;  ///< one per method, in BenchReport::methods order
};

struct BenchReport {
  std::string title;
  std::vector<MethodInfo> methods;  ///< the first one is the baseline of the improvements
  std::vector<ReportRow> rows;      ///< sequences in the order of the records, then cameras
  /// Means of the row medians over the rows where every method has a median (mean_rows of them);
  /// runs and failures are totals over all rows.
  ReportRow mean;
  size_t mean_rows = 0;
  std::vector<RunRecord> runs;
};

/// Median of values (average of the two middle ones for an even count); NaN when empty.
double median(std::vector<double> values);
/// Quantile q in [0, 1] with linear interpolation between order statistics; values sorted.
double quantileSorted(const std::vector<double>& sorted, double q);

/// Builds the tables. Records of methods not in `methods` are ignored.
BenchReport makeReport(const std::string& title, const std::vector<MethodInfo>& methods, std::vector<RunRecord> runs);

/// "0.0123 (1)": the median with 4 decimals and the failures; "fail (5)" without a successful run.
std::string cellText(const ReportCell& c);

/// What the table shows, in one paragraph.
std::string reportCaption(const BenchReport& r);
/// The summary table as text cells: the header, one line per row, the mean row.
std::vector<std::vector<std::string>> summaryTable(const BenchReport& r);
/// Silent failures as text cells: a header, one line per row, the totals; per method "F (R/N)":
/// F frames over the N successful runs that counted them, R of those runs with any. Only the
/// header when no run has a count.
std::vector<std::vector<std::string>> silentTable(const BenchReport& r);
/// The failed runs as text cells: a header, then method, sequence, camera, direction, run, reason.
std::vector<std::vector<std::string>> failureTable(const BenchReport& r);

std::string reportMarkdown(const BenchReport& r);
std::string reportCsv(const BenchReport& r);
std::string reportJson(const BenchReport& r);

/// The top view of one run after the Sim(3) alignment: the associated reference and estimate
/// positions in the plane of the two axes of largest extent.
struct TopView {
  std::string seq, camera, method;
  std::string axes;  ///< e.g. "xy"
  std::vector<std::array<double, 2>> ref, est;
};

/// One self-contained page: the table, APE box plots per sequence and method, the median run's
/// trajectory over the ground truth per sequence and method, and the cumulative distribution of
/// APE over all runs per method (failed runs count in the total, so a curve ends below 1).
std::string reportHtml(const BenchReport& r, const std::vector<TopView>& views);

}  // namespace dsmloop::bench
