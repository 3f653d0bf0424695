// The report tables from fabricated run records; every expected number is worked out by hand in
// the comments.
#include "dsmloop/bench/report.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

namespace dsmloop::bench {
namespace {

RunRecord ok(const std::string& m, const std::string& seq, const std::string& cam, const std::string& dir, int run, double ape,
             long loops = 0) {
  RunRecord r;
  r.method = m, r.seq = seq, r.camera = cam, r.dir = dir, r.run = run, r.ok = true, r.ape = ape, r.loops = loops;
  return r;
}
RunRecord failed(const std::string& m, const std::string& seq, const std::string& cam, const std::string& dir, int run,
                 const std::string& why, long loops = 0) {
  RunRecord r = ok(m, seq, cam, dir, run, std::nan(""), loops);
  r.ok = false, r.reason = why;
  return r;
}

// 2 sequences x 2 cameras x 2 methods x 3 runs (fwd 1, fwd 2, bwd 1):
//   s1 left   dsm 0.10 0.30 0.20 -> 0.20 (0)   corner 0.10 0.12 fail -> 0.11 (1)   (0.20-0.11)/0.20 = +45 %
//   s1 right  dsm 0.40 0.50 0.60 -> 0.50 (0)   corner 0.25 0.75 0.50 -> 0.50 (0)   0 %
//   s2 left   dsm 1.0 2.0 3.0    -> 2.0 (0)    corner 4.0 1.0 3.0   -> 3.0 (0)     (2-3)/2 = -50 %
//   s2 right  dsm fail x3        -> fail (3)   corner 0.2 0.2 0.2   -> 0.2 (0)     none
//   mean over the 3 complete rows: dsm (0.2+0.5+2)/3 = 0.9, corner (0.11+0.5+3)/3 = 1.20333,
//   (0.9-1.20333)/0.9 = -33.7037 %; failures 3 and 1.
std::vector<RunRecord> fabricated() {
  std::vector<RunRecord> v;
  const auto three = [&](const std::string& m, const std::string& s, const std::string& c, double a, double b, double d) {
    v.push_back(ok(m, s, c, "fwd", 1, a)), v.push_back(ok(m, s, c, "fwd", 2, b)), v.push_back(ok(m, s, c, "bwd", 1, d));
  };
  three("dsm", "s1", "left", 0.10, 0.30, 0.20);
  v.push_back(ok("dsm-corner", "s1", "left", "fwd", 1, 0.10));
  v.push_back(ok("dsm-corner", "s1", "left", "fwd", 2, 0.12));
  v.push_back(failed("dsm-corner", "s1", "left", "bwd", 1, "crashed: SIGSEGV"));
  three("dsm", "s1", "right", 0.40, 0.50, 0.60);
  three("dsm-corner", "s1", "right", 0.25, 0.75, 0.50);
  three("dsm", "s2", "left", 1.0, 2.0, 3.0);
  three("dsm-corner", "s2", "left", 4.0, 1.0, 3.0);
  for (int k : {1, 2}) v.push_back(failed("dsm", "s2", "right", "fwd", k, "map lost (initialised_at_end false)"));
  v.push_back(failed("dsm", "s2", "right", "bwd", 1, "timed out after 10 s"));
  three("dsm-corner", "s2", "right", 0.2, 0.2, 0.2);
  return v;
}

const std::vector<MethodInfo> kMethods = {{"dsm", false}, {"dsm-corner", false}};

TEST(BenchReport, MediansFailuresAndImprovements) {
  const BenchReport r = makeReport("t", kMethods, fabricated());
  ASSERT_EQ(r.rows.size(), 4u);
  EXPECT_EQ(r.rows[0].seq, "s1");
  EXPECT_EQ(r.rows[0].camera, "left");
  EXPECT_EQ(r.rows[3].seq, "s2");
  EXPECT_EQ(r.rows[3].camera, "right");

  const ReportCell& a = r.rows[0].cells[0];
  const ReportCell& b = r.rows[0].cells[1];
  EXPECT_DOUBLE_EQ(a.median, 0.20);
  EXPECT_EQ(a.failures, 0u);
  EXPECT_EQ(a.runs, 3u);
  EXPECT_DOUBLE_EQ(b.median, 0.11);  // even count: mean of the two middle values
  EXPECT_EQ(b.failures, 1u);
  ASSERT_TRUE(b.has_improvement);
  EXPECT_NEAR(b.improvement_pct, 45.0, 1e-9);
  EXPECT_FALSE(a.has_improvement);  // the baseline has none

  EXPECT_NEAR(r.rows[1].cells[1].improvement_pct, 0.0, 1e-9);
  EXPECT_NEAR(r.rows[2].cells[1].improvement_pct, -50.0, 1e-9);
  EXPECT_FALSE(r.rows[3].cells[0].has_median);
  EXPECT_EQ(r.rows[3].cells[0].failures, 3u);
  EXPECT_FALSE(r.rows[3].cells[1].has_improvement);
  EXPECT_DOUBLE_EQ(r.rows[3].cells[1].median, 0.2);

  EXPECT_EQ(r.mean_rows, 3u);
  EXPECT_NEAR(r.mean.cells[0].median, 0.9, 1e-12);
  EXPECT_NEAR(r.mean.cells[1].median, 3.61 / 3, 1e-12);
  EXPECT_NEAR(r.mean.cells[1].improvement_pct, 100 * (0.9 - 3.61 / 3) / 0.9, 1e-9);
  EXPECT_EQ(r.mean.cells[0].failures, 3u);
  EXPECT_EQ(r.mean.cells[1].failures, 1u);
  EXPECT_EQ(r.mean.cells[0].runs, 12u);
}

TEST(BenchReport, CellTextsAndTables) {
  const BenchReport r = makeReport("t", kMethods, fabricated());
  EXPECT_EQ(cellText(r.rows[0].cells[0]), "0.2000 (0)");
  EXPECT_EQ(cellText(r.rows[0].cells[1]), "0.1100 (1)");
  EXPECT_EQ(cellText(r.rows[3].cells[0]), "fail (3)");

  const std::string md = reportMarkdown(r);
  EXPECT_NE(md.find("| s1 | left | 0.2000 (0) | 0.1100 (1) | +45.0 % |"), std::string::npos) << md;
  EXPECT_NE(md.find("| s2 | left | 2.0000 (0) | 3.0000 (0) | -50.0 % |"), std::string::npos) << md;
  EXPECT_NE(md.find("| mean (3 of 4 rows) |  | 0.9000 (3) | 1.2033 (1) | -33.7 % |"), std::string::npos) << md;
  EXPECT_NE(md.find("## Failed runs (4 of 24)"), std::string::npos) << md;
  EXPECT_NE(md.find("| dsm-corner | s1 | left | bwd | 1 | crashed: SIGSEGV |"), std::string::npos) << md;

  const std::string csv = reportCsv(r);
  EXPECT_NE(csv.find("sequence,camera,dsm_median,dsm_failures,dsm_runs,dsm-corner_median,dsm-corner_failures,dsm-corner_runs,"
                     "dsm-corner_improvement_pct\n"),
            std::string::npos)
      << csv;
  EXPECT_NE(csv.find("s1,left,0.2,0,3,0.11,1,3,45\n"), std::string::npos) << csv;
  EXPECT_NE(csv.find("s2,right,,3,3,0.2,0,3,\n"), std::string::npos) << csv;

  const nlohmann::json j = nlohmann::json::parse(reportJson(r));
  ASSERT_EQ(j["runs"].size(), 24u);
  EXPECT_EQ(j["rows"][0]["methods"]["dsm-corner"]["failures"], 1);
  EXPECT_TRUE(j["runs"][5]["ape"].is_null());
  EXPECT_EQ(j["runs"][5]["reason"], "crashed: SIGSEGV");
  EXPECT_NEAR(j["mean"]["methods"]["dsm"]["median_ape"].get<double>(), 0.9, 1e-12);
}

TEST(BenchReport, SilentFailuresSummedOverTheSuccessfulRunsThatCountedThem) {
  // s1 left dsm: 3 + 0 (counted) and a run without a count -> "3 (1/2)"; dsm-corner: 1 + 2, and a
  // failed run's 7 does not count -> "3 (2/2)". s1 right: dsm 0 -> "0 (0/1)", dsm-corner none -> "–".
  // Totals: dsm 3 frames, 1 of 3 runs; dsm-corner 3 frames, 2 of 2 runs.
  std::vector<RunRecord> v;
  const auto with = [&](RunRecord r, long silent) {
    r.silent = silent, r.silent_checked = silent >= 0 ? 100 : -1;
    v.push_back(r);
  };
  with(ok("dsm", "s1", "left", "fwd", 1, 0.1), 3);
  with(ok("dsm", "s1", "left", "fwd", 2, 0.2), 0);
  with(ok("dsm", "s1", "left", "bwd", 1, 0.3), -1);
  with(ok("dsm-corner", "s1", "left", "fwd", 1, 0.1), 1);
  with(ok("dsm-corner", "s1", "left", "fwd", 2, 0.1), 2);
  with(failed("dsm-corner", "s1", "left", "bwd", 1, "exit code 1"), 7);
  with(ok("dsm", "s1", "right", "fwd", 1, 0.1), 0);
  with(ok("dsm-corner", "s1", "right", "fwd", 1, 0.1), -1);
  const BenchReport r = makeReport("t", kMethods, v);
  ASSERT_EQ(r.rows.size(), 2u);
  EXPECT_EQ(r.rows[0].cells[0].silent, 3);
  EXPECT_EQ(r.rows[0].cells[0].silent_runs, 1u);
  EXPECT_EQ(r.rows[0].cells[0].silent_counted, 2u);
  EXPECT_EQ(r.rows[0].cells[1].silent, 3);
  EXPECT_EQ(r.rows[0].cells[1].silent_counted, 2u);
  const auto t = silentTable(r);
  ASSERT_EQ(t.size(), 4u);  // header, two rows, totals
  EXPECT_EQ(t[1], (std::vector<std::string>{"s1", "left", "3 (1/2)", "3 (2/2)"}));
  EXPECT_EQ(t[2], (std::vector<std::string>{"s1", "right", "0 (0/1)", "–"}));
  EXPECT_EQ(t[3], (std::vector<std::string>{"total", "", "3 (1/3)", "3 (2/2)"}));
  const std::string md = reportMarkdown(r);
  EXPECT_NE(md.find("## Silent failures"), std::string::npos) << md;
  EXPECT_NE(md.find("| s1 | left | 3 (1/2) | 3 (2/2) |"), std::string::npos) << md;
  const nlohmann::json j = nlohmann::json::parse(reportJson(r));
  EXPECT_EQ(j["rows"][0]["methods"]["dsm"]["silent_failures"]["frames"], 3);
  EXPECT_EQ(j["runs"][0]["silent_failures"], 3);
  EXPECT_TRUE(j["runs"][2]["silent_failures"].is_null());
  // No run with a count: no table.
  EXPECT_EQ(silentTable(makeReport("t", kMethods, fabricated())).size(), 1u);
  EXPECT_EQ(reportMarkdown(makeReport("t", kMethods, fabricated())).find("Silent failures"), std::string::npos);
}

TEST(BenchReport, LoopsMeanAndMedianRun) {
  // loops over the successful runs only: (2 + 4) / 2 = 3; the failed run's 10 does not count
  std::vector<RunRecord> v = {ok("dsm", "s", "left", "fwd", 1, 0.3), ok("dsm", "s", "left", "fwd", 2, 0.1),
                              ok("dsm-loop", "s", "left", "fwd", 1, 0.2, 2), ok("dsm-loop", "s", "left", "fwd", 2, 0.4, 4),
                              failed("dsm-loop", "s", "left", "bwd", 1, "exit code 3", 10), ok("other", "s", "left", "fwd", 1, 9)};
  const BenchReport r = makeReport("t", {{"dsm", false}, {"dsm-loop", true}}, v);
  ASSERT_EQ(r.rows.size(), 1u);
  EXPECT_EQ(r.runs.size(), 5u);  // "other" is not a method of the report
  const ReportCell& loop = r.rows[0].cells[1];
  ASSERT_TRUE(loop.has_loops);
  EXPECT_DOUBLE_EQ(loop.loops_mean, 3.0);
  EXPECT_FALSE(r.rows[0].cells[0].has_loops);
  // median run: the lower middle of the sorted successful runs (0.1, 0.3 -> the one with 0.1)
  ASSERT_GE(r.rows[0].cells[0].median_run, 0);
  EXPECT_DOUBLE_EQ(r.runs[static_cast<size_t>(r.rows[0].cells[0].median_run)].ape, 0.1);
  EXPECT_NE(reportMarkdown(r).find("| dsm-loop loops |"), std::string::npos);
  EXPECT_NE(reportMarkdown(r).find("| 3.0 |"), std::string::npos);
}

TEST(BenchReport, QuantilesAndMedian) {
  EXPECT_DOUBLE_EQ(median({3, 1, 2}), 2);
  EXPECT_DOUBLE_EQ(median({4, 1, 3, 2}), 2.5);
  EXPECT_TRUE(std::isnan(median({})));
  EXPECT_DOUBLE_EQ(quantileSorted({1, 2, 3, 4, 5}, 0.25), 2);
  EXPECT_DOUBLE_EQ(quantileSorted({0, 10}, 0.75), 7.5);
}

TEST(BenchReport, HtmlHasTableAndPlots) {
  const BenchReport r = makeReport("t <x>", kMethods, fabricated());
  TopView v{"s1", "left", "dsm", "xy", {{0, 0}, {1, 0}, {1, 1}}, {{0, 0.1}, {1.1, 0}, {1, 0.9}}};
  const std::string html = reportHtml(r, {v});
  EXPECT_NE(html.find("<title>t &lt;x&gt;</title>"), std::string::npos);
  EXPECT_NE(html.find("<td>0.1100 (1)</td>"), std::string::npos);
  size_t svgs = 0;
  for (size_t p = html.find("<svg"); p != std::string::npos; p = html.find("<svg", p + 1)) ++svgs;
  EXPECT_EQ(svgs, 1 + 4 + 1u);  // the distribution, a box plot per row, one top view
  EXPECT_NE(html.find("cumulative distribution"), std::string::npos);
  EXPECT_NE(html.find("median runs s1 left (xy)"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
}

}  // namespace
}  // namespace dsmloop::bench
