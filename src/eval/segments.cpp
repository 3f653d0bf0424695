#include "dsmloop/eval/segments.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/stats.h"

namespace dsmloop {

namespace {

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> f;
  std::string cur;
  for (char c : line) {
    if (c == ',') {
      f.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur += c;
    }
  }
  f.push_back(cur);
  return f;
}

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t#");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t");
  return s.substr(a, b - a + 1);
}

/// Every position the same (to rounding): no alignment with a scale exists (Umeyama's variance is
/// then rounding noise, not zero).
bool positionsCoincide(const Trajectory& t) {
  if (t.empty()) return true;
  const Vec3& p0 = t.T_world_cam.front().translation();
  const double tol = 1e-9 * std::max(1.0, p0.norm());
  for (const SE3& T : t.T_world_cam)
    if ((T.translation() - p0).norm() > tol) return false;
  return true;
}

/// For each pose of est, the index of the log row with the nearest timestamp within max_diff_s.
std::vector<size_t> rowsOfPoses(const Trajectory& est, const std::vector<TrackedFrame>& log, double max_diff_s) {
  std::vector<std::pair<int64_t, size_t>> by_time;
  for (size_t r = 0; r < log.size(); ++r) by_time.emplace_back(log[r].t_ns, r);
  std::sort(by_time.begin(), by_time.end());
  const int64_t max_ns = static_cast<int64_t>(std::llround(max_diff_s * 1e9));
  std::vector<size_t> rows(est.size());
  for (size_t k = 0; k < est.size(); ++k) {
    const int64_t t = est.t_ns[k];
    auto it = std::lower_bound(by_time.begin(), by_time.end(), std::make_pair(t, size_t{0}));
    size_t best = log.size();
    int64_t best_d = 0;
    for (auto c : {it, it == by_time.begin() ? it : std::prev(it)}) {
      if (c == by_time.end()) continue;
      const int64_t d = std::abs(c->first - t);
      if (best == log.size() || d < best_d) best = c->second, best_d = d;
    }
    if (best == log.size() || best_d > max_ns)
      throw InputError(fmt::format("pose at {:.9f} s has no row in the tracking log (within {} s): the log is another run's",
                                   static_cast<double>(t) * 1e-9, max_diff_s));
    if (!log[best].posed)
      throw InputError(fmt::format("pose at {:.9f} s: the tracking log says that frame has no pose: the log is another run's",
                                   static_cast<double>(t) * 1e-9));
    rows[k] = best;
  }
  return rows;
}

/// The associated pairs of one segment: the reference's and the estimate's poses, and the
/// estimate's indices.
struct SegmentPairs {
  int segment = -1;
  std::vector<size_t> est_idx;
  Trajectory ref, est;
};
/// The association's pairs grouped by the estimate pose's segment, by segment id.
std::vector<SegmentPairs> pairsBySegment(const Trajectory& ref, const Trajectory& est, const std::vector<int>& seg,
                                         const EvalOptions& options) {
  const Association a = associate(ref, est, options.max_diff_s, options.offset_s);
  std::map<int, std::vector<size_t>> pairs_of;  // segment -> indices into the association
  for (size_t p = 0; p < a.size(); ++p) pairs_of[seg[a.est_idx[p]]].push_back(p);
  std::vector<SegmentPairs> out;
  for (const auto& [s, ps] : pairs_of) {
    SegmentPairs sp;
    sp.segment = s;
    std::vector<size_t> ri;
    for (size_t p : ps) ri.push_back(a.ref_idx[p]), sp.est_idx.push_back(a.est_idx[p]);
    sp.ref = select(ref, ri);
    sp.est = select(est, sp.est_idx);
    out.push_back(std::move(sp));
  }
  return out;
}

/// Aligns a segment's estimate onto its reference (options' alignment), in place; false when it
/// has fewer than min_poses poses or none can be found (every position the same).
bool alignSegment(SegmentPairs& sp, const EvalOptions& options, size_t min_poses, double* scale = nullptr) {
  if (sp.est.size() < min_poses || (options.correct_scale && positionsCoincide(sp.est))) return false;
  try {
    const Alignment al = alignTrajectory(sp.est, sp.ref, options);
    if (scale) *scale = al.S_ref_est.scale();
  } catch (const InputError&) {
    return false;  // positions all equal: no alignment of its own
  }
  return true;
}

/// est's poses aligned per segment; valid[k] false for a pose that is not associated, or whose
/// segment has too few poses or could not be aligned.
struct SegmentAligned {
  std::vector<SE3> P;                  ///< aligned estimate pose, by est index
  std::vector<const SE3*> ref_pose;    ///< its reference pose, by est index (only where valid)
  std::vector<bool> valid;
  std::vector<SegmentPairs> segments;  ///< owns the poses ref_pose points to
};
SegmentAligned alignPerSegment(const Trajectory& ref, const Trajectory& est, const std::vector<int>& seg, const EvalOptions& options,
                               size_t min_poses) {
  SegmentAligned out;
  out.P = est.T_world_cam;
  out.ref_pose.assign(est.size(), nullptr);
  out.valid.assign(est.size(), false);
  out.segments = pairsBySegment(ref, est, seg, options);
  for (SegmentPairs& sp : out.segments) {
    if (!alignSegment(sp, options, min_poses)) continue;
    for (size_t k = 0; k < sp.est_idx.size(); ++k) {
      out.P[sp.est_idx[k]] = sp.est.T_world_cam[k];
      out.ref_pose[sp.est_idx[k]] = &sp.ref.T_world_cam[k];
      out.valid[sp.est_idx[k]] = true;
    }
  }
  return out;
}

}  // namespace

std::vector<TrackedFrame> parseTrackingLog(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  size_t line_no = 0;
  int col_t = 1, col_tracked = 2, col_hyp = 11, col_seg = -1;
  bool header = false;
  std::vector<TrackedFrame> out;
  std::vector<std::string> hyp;  // for files without the segment column
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line == "\r") continue;
    if (line[0] == '#') {
      if (header) continue;
      header = true;
      const std::vector<std::string> names = splitCsv(line);
      col_t = col_tracked = col_hyp = -1;
      for (size_t c = 0; c < names.size(); ++c) {
        const std::string n = trim(names[c]);
        if (n == "timestamp_s") col_t = static_cast<int>(c);
        if (n == "tracked") col_tracked = static_cast<int>(c);
        if (n == "hypothesis") col_hyp = static_cast<int>(c);
        if (n == "segment") col_seg = static_cast<int>(c);
      }
      if (col_t < 0 || col_tracked < 0)
        throw InputError(source, "not a dsmloop tracking log (its header has no timestamp_s and tracked columns)");
      continue;
    }
    if (!header) throw InputError(source, "not a dsmloop tracking log (no '# frame,timestamp_s,tracked,...' header)");
    const std::vector<std::string> f = splitCsv(line);
    const int need = std::max({col_t, col_tracked, col_hyp, col_seg});
    if (static_cast<int>(f.size()) <= need)
      throw InputError(source, fmt::format("line {}: {} fields, expected at least {}", line_no, f.size(), need + 1));
    TrackedFrame fr;
    try {
      fr.t_ns = parseSecondsToNs(f[static_cast<size_t>(col_t)]);
    } catch (const InputError&) {
      throw InputError(source, fmt::format("line {}: timestamp '{}' is not a number", line_no, f[static_cast<size_t>(col_t)]));
    }
    const std::string& tr = f[static_cast<size_t>(col_tracked)];
    if (tr != "0" && tr != "1") throw InputError(source, fmt::format("line {}: tracked is '{}', expected 0 or 1", line_no, tr));
    fr.posed = tr == "1";
    if (col_seg >= 0 && fr.posed) {
      const std::string& s = f[static_cast<size_t>(col_seg)];
      char* end = nullptr;
      const long v = std::strtol(s.c_str(), &end, 10);
      if (s.empty() || *end != '\0' || v < 0 || v > 1'000'000'000)
        throw InputError(source, fmt::format("line {}: segment '{}' is not a segment id", line_no, s));
      fr.segment = static_cast<int>(v);
    }
    hyp.push_back(col_hyp >= 0 ? f[static_cast<size_t>(col_hyp)] : "");
    out.push_back(fr);
  }
  if (!header) throw InputError(source, "not a dsmloop tracking log (empty, or no header)");
  if (col_seg < 0) {
    // An older log: segments from the initialisations.
    int s = -1;
    bool prev_init = false;
    for (size_t r = 0; r < out.size(); ++r) {
      const bool init = out[r].posed && hyp[r] == "initialisation";
      if (init && !prev_init) ++s;
      prev_init = init;
      if (out[r].posed) out[r].segment = std::max(s, 0);
    }
  }
  return out;
}

std::vector<TrackedFrame> readTrackingLog(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "cannot open the tracking log");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parseTrackingLog(ss.str(), path);
}

std::vector<int> segmentsOfPoses(const Trajectory& est, const std::vector<TrackedFrame>& log, double max_diff_s) {
  const std::vector<size_t> rows = rowsOfPoses(est, log, max_diff_s);
  std::vector<int> seg(est.size());
  for (size_t k = 0; k < est.size(); ++k) seg[k] = log[rows[k]].segment;
  return seg;
}

PerSegmentResult evaluatePerSegment(const Trajectory& ref, const Trajectory& est, const std::vector<int>& est_segment,
                                    const EvalOptions& options, size_t min_poses) {
  options.check();
  if (est_segment.size() != est.size()) throw std::invalid_argument("evaluatePerSegment: one segment per pose");
  const PoseRelation rel = parsePoseRelation(options.pose_relation);
  PerSegmentResult res;
  double sum = 0;
  for (SegmentPairs& sp : pairsBySegment(ref, est, est_segment, options)) {
    SegmentScore sc;
    sc.segment = sp.segment;
    sc.poses = sp.est.size();
    sc.path_m = pathLength(sp.ref);
    sc.scored = alignSegment(sp, options, min_poses, &sc.scale);
    if (sc.scored) {
      sc.ape = computeApe(sp.ref, sp.est, rel).stats;
      res.poses_scored += sc.poses;
      sum += static_cast<double>(sc.poses) * sc.ape.rmse;
    } else {
      res.poses_unscored += sc.poses;
    }
    res.segments.push_back(sc);
  }
  if (res.poses_scored == 0)
    throw InputError(fmt::format("per segment: no segment has {} associated poses that can be aligned", min_poses));
  res.weighted_rmse = sum / static_cast<double>(res.poses_scored);
  return res;
}

void SilentFailureOptions::check() const {
  requireOption(window >= 1 && window <= 100000, "silent.window", "must be in [1, 100000] frames");
  requireOption(std::isfinite(median_factor) && median_factor > 0, "silent.median_factor", "must be > 0");
  requireOption(std::isfinite(path_share) && path_share >= 0, "silent.path_share", "must be >= 0");
  requireOption(std::isfinite(angle_deg) && angle_deg >= 0, "silent.angle_deg", "must be >= 0");
  requireOption(min_segment_poses >= 3, "silent.min_segment_poses", "must be >= 3");
}

SilentFailureResult countSilentFailures(const Trajectory& ref, const Trajectory& est, const std::vector<TrackedFrame>& log,
                                        const EvalOptions& options, const SilentFailureOptions& silent) {
  options.check();
  silent.check();
  std::vector<int> seg(est.size(), 0);
  std::vector<long> order;  // play order: est index, or -1 for a frame without a checkable pose
  if (log.empty()) {
    for (size_t k = 0; k < est.size(); ++k) order.push_back(static_cast<long>(k));
  } else {
    const std::vector<size_t> rows = rowsOfPoses(est, log, options.max_diff_s);
    order.assign(log.size(), -1);
    for (size_t k = est.size(); k-- > 0;) {  // a row paired twice keeps its first pose
      seg[k] = log[rows[k]].segment;
      order[rows[k]] = static_cast<long>(k);
    }
  }
  const SegmentAligned al = alignPerSegment(ref, est, seg, options, static_cast<size_t>(silent.min_segment_poses));
  for (long& k : order)
    if (k >= 0 && !al.valid[static_cast<size_t>(k)]) k = -1;

  SilentFailureResult res;
  std::vector<SilentFailure> all;
  const auto pos = [&](long k) { return *al.ref_pose[static_cast<size_t>(k)]; };
  for (size_t p = 0; p < order.size(); ++p) {
    const long i = order[p];
    if (i < 0) continue;
    const int s = seg[static_cast<size_t>(i)];
    size_t qj = p;
    for (size_t q = p >= static_cast<size_t>(silent.window) ? p - static_cast<size_t>(silent.window) : 0; q < p; ++q)
      if (order[q] >= 0 && seg[static_cast<size_t>(order[q])] == s) {
        qj = q;
        break;
      }
    if (qj == p) continue;  // the first pose of its segment
    const long j = order[qj];
    double path = 0;
    long last = j;
    for (size_t q = qj + 1; q <= p; ++q) {
      const long k = order[q];
      if (k < 0 || seg[static_cast<size_t>(k)] != s) continue;
      path += (pos(k).translation() - pos(last).translation()).norm();
      last = k;
    }
    const SE3 Q_rel = pos(j).inverse() * pos(i);
    const SE3 P_rel = al.P[static_cast<size_t>(j)].inverse() * al.P[static_cast<size_t>(i)];
    const SE3 E = Q_rel.inverse() * P_rel;
    SilentFailure f;
    f.t_ns = est.t_ns[static_cast<size_t>(i)];
    f.from_t_ns = est.t_ns[static_cast<size_t>(j)];
    f.segment = s;
    f.t_err = E.translation().norm();
    f.r_err_deg = poseError(E, PoseRelation::AngleDeg);
    f.path_m = path;
    all.push_back(f);
  }
  res.checked = all.size();
  if (all.empty()) return res;
  std::vector<double> te, re;
  for (const SilentFailure& f : all) te.push_back(f.t_err), re.push_back(f.r_err_deg);
  res.median_t = median(te);
  res.median_r_deg = median(re);
  res.bound_t_factor = silent.median_factor * res.median_t;
  res.bound_r_deg = silent.angle_deg;  // absolute: the rotation has no hovering case, and a run drifting in rotation raises its median
  for (const SilentFailure& f : all)
    if (f.t_err > std::max(res.bound_t_factor, silent.path_share * f.path_m) || f.r_err_deg > res.bound_r_deg)
      res.failures.push_back(f);
  return res;
}

nlohmann::json perSegmentJson(const PerSegmentResult& r) {
  nlohmann::json segs = nlohmann::json::array();
  for (const SegmentScore& sc : r.segments)
    segs.push_back({{"segment", sc.segment}, {"poses", sc.poses}, {"path_m", sc.path_m}, {"scored", sc.scored},
                    {"rmse", sc.scored ? nlohmann::json(sc.ape.rmse) : nlohmann::json(nullptr)},
                    {"scale", sc.scored ? nlohmann::json(sc.scale) : nlohmann::json(nullptr)}});
  return {{"weighted_rmse", r.weighted_rmse}, {"poses_scored", r.poses_scored}, {"poses_unscored", r.poses_unscored}, {"segments", segs}};
}

nlohmann::json silentFailuresJson(const SilentFailureResult& r, const SilentFailureOptions& o, size_t max_listed) {
  nlohmann::json frames = nlohmann::json::array();
  for (size_t k = 0; k < r.failures.size() && k < max_listed; ++k) {
    const SilentFailure& f = r.failures[k];
    frames.push_back({{"t_s", static_cast<double>(f.t_ns) * 1e-9}, {"from_t_s", static_cast<double>(f.from_t_ns) * 1e-9},
                      {"segment", f.segment}, {"t_err_m", f.t_err}, {"r_err_deg", f.r_err_deg}, {"path_m", f.path_m}});
  }
  return {{"checked", r.checked},
          {"failures", r.failures.size()},
          {"median_t_m", r.median_t},
          {"median_r_deg", r.median_r_deg},
          {"rule", {{"window_frames", o.window}, {"median_factor", o.median_factor}, {"path_share", o.path_share},
                    {"angle_deg", o.angle_deg}}},
          {"bound_r_deg", r.bound_r_deg},
          {"bound_t_median_m", r.bound_t_factor},
          {"frames", frames},
          {"frames_listed", std::min(r.failures.size(), max_listed)}};
}

}  // namespace dsmloop
