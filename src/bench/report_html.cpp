// report.html: the table and the SVG plots (box plots, top views, cumulative APE distribution).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "dsmloop/bench/report.h"
#include "svg.h"

namespace dsmloop::bench {
namespace {

std::string htmlTable(const std::vector<std::vector<std::string>>& t) {
  std::string s = "<table>\n";
  for (size_t i = 0; i < t.size(); ++i) {
    const char* tag = i == 0 ? "th" : "td";
    s += "<tr>";
    for (const std::string& cell : t[i]) s += fmt::format("<{0}>{1}</{0}>", tag, svg::escape(cell));
    s += "</tr>\n";
  }
  return s + "</table>\n";
}

std::string boxPlot(const BenchReport& r, const ReportRow& row) {
  const size_t m = r.methods.size();
  svg::Plot p(static_cast<int>(90 + 110 * m), 280, "APE " + row.seq + " " + row.camera);
  double hi = 0;
  for (const ReportCell& c : row.cells)
    for (double v : c.apes) hi = std::max(hi, v);
  p.setRanges(0, static_cast<double>(m), 0, hi > 0 ? hi * 1.08 : 1);
  p.axes("", "APE RMSE [m]", false);
  for (size_t k = 0; k < m; ++k) {
    const ReportCell& c = row.cells[k];
    const double cx = k + 0.5, w = 0.3;
    const std::string col = svg::colour(k);
    p.textPx(p.x(cx), p.y.p0 + 15, r.methods[k].name, "middle", 11);
    p.textPx(p.x(cx), p.y.p0 + 28, fmt::format("{} ok, {} failed", c.apes.size(), c.failures), "middle", 9);
    if (c.apes.empty()) continue;
    const double q1 = quantileSorted(c.apes, 0.25), q2 = quantileSorted(c.apes, 0.5), q3 = quantileSorted(c.apes, 0.75);
    const double iqr = q3 - q1;
    double lo = q1, hi_w = q3;
    for (double v : c.apes) {
      if (v >= q1 - 1.5 * iqr) lo = std::min(lo, v);
      if (v <= q3 + 1.5 * iqr) hi_w = std::max(hi_w, v);
    }
    p.line(cx, lo, cx, q1, col);
    p.line(cx, q3, cx, hi_w, col);
    p.line(cx - w / 2, lo, cx + w / 2, lo, col);
    p.line(cx - w / 2, hi_w, cx + w / 2, hi_w, col);
    p.rect(cx - w, q1, cx + w, q3, col, "none");
    p.line(cx - w, q2, cx + w, q2, col, 2.5);
    for (double v : c.apes)
      if (v < lo || v > hi_w) p.circle(cx, v, 3, col);
  }
  return p.str();
}

std::string topViewPlot(const BenchReport& r, const std::string& seq, const std::string& camera,
                        const std::vector<const TopView*>& views) {
  svg::Plot p(420, 420, "median runs " + seq + " " + camera + " (" + views.front()->axes + ")");
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const TopView* v : views)
    for (const auto* pts : {&v->ref, &v->est})
      for (const auto& q : *pts) x0 = std::min(x0, q[0]), x1 = std::max(x1, q[0]), y0 = std::min(y0, q[1]), y1 = std::max(y1, q[1]);
  p.setEqualRanges(x0, x1, y0, y1);
  const std::string ax = views.front()->axes;
  p.axes(ax.substr(0, 1) + " [m]", ax.substr(1, 1) + " [m]");
  // the longest reference of the runs shown (they may cover different parts of the sequence)
  const TopView* longest = *std::max_element(views.begin(), views.end(), [](const TopView* a, const TopView* b) { return a->ref.size() < b->ref.size(); });
  p.polyline(longest->ref, "#888", 2);
  std::vector<std::pair<std::string, std::string>> legend = {{"ground truth", "#888"}};
  for (size_t k = 0; k < r.methods.size(); ++k)
    for (const TopView* v : views)
      if (v->method == r.methods[k].name) {
        p.polyline(v->est, svg::colour(k), 1.2);
        legend.emplace_back(v->method, svg::colour(k));
      }
  p.legend(legend);
  return p.str();
}

std::string cdfPlot(const BenchReport& r) {
  svg::Plot p(680, 380, "cumulative distribution of APE over all runs (failed runs count in the total)");
  double lo = 1e300, hi = 0;
  for (const RunRecord& x : r.runs)
    if (x.ok && x.ape > 0) lo = std::min(lo, x.ape), hi = std::max(hi, x.ape);
  if (hi <= 0) lo = 1e-3, hi = 1;
  p.setRanges(lo / 1.5, hi * 1.5, 0, 1, true);
  p.axes("APE RMSE [m] (log)", "fraction of runs with APE below x");
  std::vector<std::pair<std::string, std::string>> legend;
  for (size_t k = 0; k < r.methods.size(); ++k) {
    std::vector<double> apes;
    size_t total = 0;
    for (const RunRecord& x : r.runs)
      if (x.method == r.methods[k].name) {
        ++total;
        if (x.ok) apes.push_back(std::max(x.ape, lo / 1.5));
      }
    if (!total) continue;
    std::sort(apes.begin(), apes.end());
    std::vector<std::array<double, 2>> pts = {{lo / 1.5, 0}};
    for (size_t i = 0; i < apes.size(); ++i) {
      pts.push_back({apes[i], static_cast<double>(i) / total});
      pts.push_back({apes[i], static_cast<double>(i + 1) / total});
    }
    pts.push_back({hi * 1.5, static_cast<double>(apes.size()) / total});
    p.polyline(pts, svg::colour(k), 2);
    legend.emplace_back(fmt::format("{} ({}/{})", r.methods[k].name, apes.size(), total), svg::colour(k));
  }
  p.legend(legend);
  return p.str();
}

}  // namespace

std::string reportHtml(const BenchReport& r, const std::vector<TopView>& views) {
  std::string s = "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" + svg::escape(r.title) +
                  "</title>\n<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
                  "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}svg{margin:4px}</style></head><body>\n";
  s += "<h1>" + svg::escape(r.title) + "</h1>\n<p>" + svg::escape(reportCaption(r)) + "</p>\n" + htmlTable(summaryTable(r));
  if (const auto failed = failureTable(r); failed.size() > 1)
    s += fmt::format("<h2>Failed runs ({} of {})</h2>\n", failed.size() - 1, r.runs.size()) + htmlTable(failed);
  s += "<h2>Cumulative distribution</h2>\n" + cdfPlot(r);
  s += "<h2>APE per sequence and method</h2>\n<div>\n";
  for (const ReportRow& row : r.rows) s += boxPlot(r, row);
  s += "</div>\n<h2>Median runs over the ground truth (after Sim(3) alignment)</h2>\n<div>\n";
  for (const ReportRow& row : r.rows) {
    std::vector<const TopView*> mine;
    for (const TopView& v : views)
      if (v.seq == row.seq && v.camera == row.camera && !v.ref.empty()) mine.push_back(&v);
    if (!mine.empty()) s += topViewPlot(r, row.seq, row.camera, mine);
  }
  s += "</div>\n</body></html>\n";
  return s;
}

}  // namespace dsmloop::bench
