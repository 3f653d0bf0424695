#include "dsmloop/loop/loop_io.h"
#include "dsmloop/util/atomic_file.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "dsmloop/util/error.h"
#include "dsmloop/util/stats.h"

namespace dsmloop {

namespace {
constexpr const char* kHeader =
    "query_kf,match_kf,query_t_ns,match_t_ns,bow_score,orb_matches,pnp_inliers_query,pnp_inliers_match,"
    "projection_matches,sim3_inliers,mean_residual_px,scale,accepted,reason,tx,ty,tz,direct";

double maxOf(const std::vector<double>& v) { return v.empty() ? 0 : *std::max_element(v.begin(), v.end()); }
}  // namespace

void writeLoopsCsv(const std::string& path, const std::vector<LoopRecord>& records) {
  AtomicFile file(path);
  std::ostream& out = file.stream();
  out << kHeader << "\n";
  for (const LoopRecord& r : records) {
    const Sim3VerifyResult& v = r.verification;
    const Vec3& t = v.S_match_query.translation();
    out << fmt::format("{},{},{},{},{:.5f},{},{},{},{},{},{:.4f},{:.6f},{},{},{:.6g},{:.6g},{:.6g},{}\n", r.query_kf, r.match_kf,
                       r.query_t_ns, r.match_t_ns, r.bow_score, v.orb_matches, v.pnp_inliers_query, v.pnp_inliers_match,
                       v.projection_matches, v.sim3_inliers, v.mean_residual_px, v.scale, r.accepted ? 1 : 0,
                       r.reason.empty() ? "-" : r.reason, t.x(), t.y(), t.z(), r.direct.empty() ? "-" : r.direct);
  }
  file.commit();
}

std::vector<std::pair<int64_t, int64_t>> readAcceptedLoops(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, "cannot open");
  std::string line;
  if (!std::getline(in, line) || line.rfind("query_kf,match_kf,query_t_ns,match_t_ns", 0) != 0)
    throw InputError(path, "not a loops.csv (first line must be its header)");
  std::vector<std::pair<int64_t, int64_t>> out;
  int n = 1;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) f.push_back(cell);
    // 14: files written before the translation columns, 17: before the direct refinement's
    if (f.size() != 14 && f.size() != 17 && f.size() != 18)
      throw InputError(path, fmt::format("line {}: expected 18 fields, found {}", n, f.size()));
    try {
      if (f[12] == "1") out.push_back({std::stoll(f[2]), std::stoll(f[3])});
    } catch (const std::exception&) {
      throw InputError(path, fmt::format("line {}: bad timestamp", n));
    }
  }
  return out;
}

nlohmann::json loopStatsJson(const LoopStats& s, bool enabled) {
  nlohmann::json rej = nlohmann::json::object();
  for (const auto& [why, n] : s.rejected) rej[why] = n;
  nlohmann::json direct = nlohmann::json::object();
  for (const auto& [what, n] : s.direct) direct[what] = n;
  return {{"enabled", enabled},
          {"queries", s.queries},
          {"candidates", s.candidates},
          {"verified", s.verified},
          {"accepted", s.accepted},
          {"accepted_consistent", s.consistent_loops},
          {"rejected", rej},
          {"direct_refinement", direct},
          {"pgo_runs", s.pgo_runs},
          {"pgo_ms_total", s.pgo_ms_total},
          {"pgo_ms_max", s.pgo_ms_max},
          {"verify_ms_median", median(s.verify_ms)},
          {"verify_ms_max", maxOf(s.verify_ms)},
          {"correction_latency_ms_median", median(s.latency_ms)},
          {"correction_latency_ms_max", maxOf(s.latency_ms)}};
}

}  // namespace dsmloop
