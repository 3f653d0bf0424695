// The report tables: medians, failures, improvements, loops, the mean row; Markdown, CSV, JSON.
#include "dsmloop/bench/report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

namespace dsmloop::bench {

double median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  return quantileSorted(values, 0.5);
}

double quantileSorted(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return std::numeric_limits<double>::quiet_NaN();
  const double pos = std::clamp(q, 0.0, 1.0) * static_cast<double>(sorted.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (pos - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

namespace {

void setImprovement(ReportCell& c, const ReportCell& base) {
  if (c.has_median && base.has_median && base.median > 0) {
    c.has_improvement = true;
    c.improvement_pct = 100.0 * (base.median - c.median) / base.median;
  }
}

ReportCell makeCell(const std::vector<RunRecord>& runs, const std::vector<size_t>& idx, bool loops) {
  ReportCell c;
  std::vector<std::pair<double, size_t>> ok;
  double loop_sum = 0;
  for (size_t i : idx) {
    ++c.runs;
    if (!runs[i].ok) {
      ++c.failures;
      continue;
    }
    ok.emplace_back(runs[i].ape, i);
    loop_sum += static_cast<double>(runs[i].loops);
    if (runs[i].silent >= 0) {
      ++c.silent_counted;
      c.silent += runs[i].silent;
      c.silent_runs += runs[i].silent > 0;
    }
  }
  std::sort(ok.begin(), ok.end());
  for (const auto& [ape, i] : ok) c.apes.push_back(ape);
  if (!ok.empty()) {
    c.has_median = true;
    c.median = quantileSorted(c.apes, 0.5);
    c.median_run = static_cast<int>(ok[(ok.size() - 1) / 2].second);
    if (loops) c.has_loops = true, c.loops_mean = loop_sum / static_cast<double>(ok.size());
  }
  return c;
}

void makeMeanRow(BenchReport& r) {
  const size_t m = r.methods.size();
  r.mean.seq = "mean";
  r.mean.cells.assign(m, ReportCell{});
  std::vector<double> sums(m, 0.0), loop_sums(m, 0.0);
  std::vector<size_t> loop_rows(m, 0);
  for (const ReportRow& row : r.rows) {
    const bool complete = std::all_of(row.cells.begin(), row.cells.end(), [](const ReportCell& c) { return c.has_median; });
    r.mean_rows += complete;
    for (size_t k = 0; k < m; ++k) {
      r.mean.cells[k].runs += row.cells[k].runs;
      r.mean.cells[k].failures += row.cells[k].failures;
      r.mean.cells[k].silent += row.cells[k].silent;
      r.mean.cells[k].silent_runs += row.cells[k].silent_runs;
      r.mean.cells[k].silent_counted += row.cells[k].silent_counted;
      if (complete) sums[k] += row.cells[k].median;
      if (row.cells[k].has_loops) loop_sums[k] += row.cells[k].loops_mean, ++loop_rows[k];
    }
  }
  for (size_t k = 0; k < m; ++k) {
    ReportCell& c = r.mean.cells[k];
    if (r.mean_rows) c.has_median = true, c.median = sums[k] / static_cast<double>(r.mean_rows);
    if (loop_rows[k]) c.has_loops = true, c.loops_mean = loop_sums[k] / static_cast<double>(loop_rows[k]);
    if (k > 0) setImprovement(c, r.mean.cells[0]);
  }
}

std::string improvementText(const ReportCell& c) { return c.has_improvement ? fmt::format("{:+.1f} %", c.improvement_pct) : "–"; }
std::string loopsText(const ReportCell& c) { return c.has_loops ? fmt::format("{:.1f}", c.loops_mean) : "–"; }

/// The table's columns after sequence and camera, as (header, text of a cell) pairs.
std::vector<std::string> headerCells(const BenchReport& r) {
  std::vector<std::string> h = {"sequence", "camera"};
  for (size_t k = 0; k < r.methods.size(); ++k) {
    h.push_back(r.methods[k].name);
    if (k > 0) h.push_back(r.methods[k].name + " vs " + r.methods[0].name);
    if (r.methods[k].loops) h.push_back(r.methods[k].name + " loops");
  }
  return h;
}

std::vector<std::string> rowCells(const BenchReport& r, const ReportRow& row, const std::string& seq_label) {
  std::vector<std::string> v = {seq_label, row.camera};
  for (size_t k = 0; k < r.methods.size(); ++k) {
    v.push_back(cellText(row.cells[k]));
    if (k > 0) v.push_back(improvementText(row.cells[k]));
    if (r.methods[k].loops) v.push_back(loopsText(row.cells[k]));
  }
  return v;
}

std::string markdownLine(const std::vector<std::string>& cells) {
  std::string s = "|";
  for (const std::string& c : cells) s += " " + c + " |";
  return s + "\n";
}

std::string num(double v, bool has) { return has ? fmt::format("{:.6g}", v) : ""; }

nlohmann::json cellJson(const ReportCell& c) {
  nlohmann::json j = {{"runs", c.runs}, {"failures", c.failures}};
  j["median_ape"] = c.has_median ? nlohmann::json(c.median) : nlohmann::json(nullptr);
  if (c.has_improvement) j["improvement_pct"] = c.improvement_pct;
  if (c.has_loops) j["loops_mean"] = c.loops_mean;
  if (c.silent_counted) j["silent_failures"] = {{"frames", c.silent}, {"runs_with_any", c.silent_runs}, {"runs_counted", c.silent_counted}};
  return j;
}

nlohmann::json rowJson(const BenchReport& r, const ReportRow& row) {
  nlohmann::json j = {{"sequence", row.seq}, {"camera", row.camera}};
  for (size_t k = 0; k < r.methods.size(); ++k) j["methods"][r.methods[k].name] = cellJson(row.cells[k]);
  return j;
}

nlohmann::json finiteOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json knownOrNull(long v) { return v >= 0 ? nlohmann::json(v) : nlohmann::json(nullptr); }

}  // namespace

std::string reportCaption(const BenchReport& r) {
  return "Median APE RMSE [m] after Sim(3) alignment over the runs of each method (both directions pooled), "
         "failed runs in parentheses; improvement in % of the median over " +
         (r.methods.empty() ? std::string("the first method") : r.methods[0].name) +
         " (positive: lower error). The mean row averages the medians over the rows where every method has one; "
         "its failures are totals.";
}

BenchReport makeReport(const std::string& title, const std::vector<MethodInfo>& methods, std::vector<RunRecord> runs) {
  BenchReport r;
  r.title = title;
  r.methods = methods;
  const auto methodIndex = [&](const std::string& name) {
    for (size_t k = 0; k < methods.size(); ++k)
      if (methods[k].name == name) return static_cast<int>(k);
    return -1;
  };
  std::erase_if(runs, [&](const RunRecord& x) { return methodIndex(x.method) < 0; });
  r.runs = std::move(runs);
  // rows: sequences in order of appearance, then cameras left before right
  std::vector<std::string> seqs;
  for (const RunRecord& x : r.runs)
    if (std::find(seqs.begin(), seqs.end(), x.seq) == seqs.end()) seqs.push_back(x.seq);
  for (const std::string& seq : seqs)
    for (const char* cam : {"left", "right"}) {
      std::vector<std::vector<size_t>> idx(methods.size());
      bool any = false;
      for (size_t i = 0; i < r.runs.size(); ++i)
        if (r.runs[i].seq == seq && r.runs[i].camera == cam) idx[methodIndex(r.runs[i].method)].push_back(i), any = true;
      if (!any) continue;
      ReportRow row{seq, cam, {}};
      for (size_t k = 0; k < methods.size(); ++k) row.cells.push_back(makeCell(r.runs, idx[k], methods[k].loops));
      for (size_t k = 1; k < methods.size(); ++k) setImprovement(row.cells[k], row.cells[0]);
      r.rows.push_back(std::move(row));
    }
  makeMeanRow(r);
  return r;
}

std::string cellText(const ReportCell& c) {
  return c.has_median ? fmt::format("{:.4f} ({})", c.median, c.failures) : fmt::format("fail ({})", c.failures);
}

std::vector<std::vector<std::string>> summaryTable(const BenchReport& r) {
  std::vector<std::vector<std::string>> t = {headerCells(r)};
  for (const ReportRow& row : r.rows) t.push_back(rowCells(r, row, row.seq));
  t.push_back(rowCells(r, r.mean, fmt::format("mean ({} of {} rows)", r.mean_rows, r.rows.size())));
  return t;
}

std::vector<std::vector<std::string>> silentTable(const BenchReport& r) {
  std::vector<std::vector<std::string>> t = {{"sequence", "camera"}};
  for (const MethodInfo& m : r.methods) t[0].push_back(m.name);
  const bool any = std::any_of(r.runs.begin(), r.runs.end(), [](const RunRecord& x) { return x.ok && x.silent >= 0; });
  if (!any) return t;
  const auto line = [&](const ReportRow& row, const std::string& label) {
    std::vector<std::string> v = {label, row.camera};
    for (const ReportCell& c : row.cells)
      v.push_back(c.silent_counted ? fmt::format("{} ({}/{})", c.silent, c.silent_runs, c.silent_counted) : "–");
    t.push_back(v);
  };
  for (const ReportRow& row : r.rows) line(row, row.seq);
  line(r.mean, "total");
  return t;
}

std::vector<std::vector<std::string>> failureTable(const BenchReport& r) {
  std::vector<std::vector<std::string>> t = {{"method", "sequence", "camera", "direction", "run", "reason"}};
  for (const RunRecord& x : r.runs)
    if (!x.ok) t.push_back({x.method, x.seq, x.camera, x.dir, std::to_string(x.run), x.reason});
  return t;
}

std::string reportMarkdown(const BenchReport& r) {
  std::string s = "# " + r.title + "\n\n" + reportCaption(r) + "\n\n";
  const auto table = [&](const std::vector<std::vector<std::string>>& t) {
    s += markdownLine(t[0]);
    s += markdownLine(std::vector<std::string>(t[0].size(), "---"));
    for (size_t i = 1; i < t.size(); ++i) s += markdownLine(t[i]);
  };
  table(summaryTable(r));
  const auto silent = silentTable(r);
  if (silent.size() > 1) {
    s += "\n## Silent failures\n\nFrames with a pose wrong over the 10 frames before it while tracking reported no loss "
         "(docs/eval.md): frames (runs with any / successful runs counted).\n\n";
    table(silent);
  }
  const auto failed = failureTable(r);
  if (failed.size() > 1) {
    s += fmt::format("\n## Failed runs ({} of {})\n\n", failed.size() - 1, r.runs.size());
    table(failed);
  }
  return s;
}

std::string reportCsv(const BenchReport& r) {
  std::string s = "sequence,camera";
  for (size_t k = 0; k < r.methods.size(); ++k) {
    const std::string& m = r.methods[k].name;
    s += "," + m + "_median," + m + "_failures," + m + "_runs";
    if (k > 0) s += "," + m + "_improvement_pct";
    if (r.methods[k].loops) s += "," + m + "_loops_mean";
  }
  s += "\n";
  for (const ReportRow* row : [&] {
         std::vector<const ReportRow*> all;
         for (const ReportRow& x : r.rows) all.push_back(&x);
         all.push_back(&r.mean);
         return all;
       }()) {
    s += row->seq + "," + row->camera;
    for (size_t k = 0; k < r.methods.size(); ++k) {
      const ReportCell& c = row->cells[k];
      s += fmt::format(",{},{},{}", num(c.median, c.has_median), c.failures, c.runs);
      if (k > 0) s += "," + num(c.improvement_pct, c.has_improvement);
      if (r.methods[k].loops) s += "," + num(c.loops_mean, c.has_loops);
    }
    s += "\n";
  }
  return s;
}

std::string reportJson(const BenchReport& r) {
  nlohmann::json j;
  j["title"] = r.title;
  j["methods"] = nlohmann::json::array();
  for (const MethodInfo& m : r.methods) j["methods"].push_back({{"name", m.name}, {"loops", m.loops}});
  j["rows"] = nlohmann::json::array();
  for (const ReportRow& row : r.rows) j["rows"].push_back(rowJson(r, row));
  j["mean"] = rowJson(r, r.mean);
  j["mean"]["rows_averaged"] = r.mean_rows;
  j["runs"] = nlohmann::json::array();
  for (const RunRecord& x : r.runs)
    j["runs"].push_back({{"method", x.method}, {"seq", x.seq}, {"camera", x.camera}, {"dir", x.dir}, {"run", x.run},
                         {"ok", x.ok}, {"reason", x.reason}, {"ape", finiteOrNull(x.ape)}, {"frames", knownOrNull(x.frames)},
                         {"tracked", knownOrNull(x.tracked)}, {"keyframes", knownOrNull(x.keyframes)}, {"loops", x.loops},
                         {"fps", finiteOrNull(x.fps)}, {"wall_s", finiteOrNull(x.wall_s)}, {"silent_failures", knownOrNull(x.silent)},
                         {"silent_checked", knownOrNull(x.silent_checked)}, {"segments", knownOrNull(x.segments)},
                         {"ape_per_segment", finiteOrNull(x.ape_per_segment)}});
  return j.dump(2) + "\n";
}

}  // namespace dsmloop::bench
