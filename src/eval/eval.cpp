#include "dsmloop/eval/eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "dsmloop/geometry/umeyama.h"
#include "dsmloop/util/error.h"

namespace dsmloop {

PoseRelation parsePoseRelation(const std::string& name) {
  if (name == "trans_part") return PoseRelation::TransPart;
  if (name == "angle_deg") return PoseRelation::AngleDeg;
  if (name == "angle_rad") return PoseRelation::AngleRad;
  if (name == "rot_part") return PoseRelation::RotPart;
  if (name == "full") return PoseRelation::Full;
  throw InputError("pose relation '" + name + "': expected trans_part, angle_deg, angle_rad, rot_part or full");
}

std::string toString(PoseRelation r) {
  switch (r) {
    case PoseRelation::TransPart: return "trans_part";
    case PoseRelation::AngleDeg: return "angle_deg";
    case PoseRelation::AngleRad: return "angle_rad";
    case PoseRelation::RotPart: return "rot_part";
    case PoseRelation::Full: return "full";
  }
  return "trans_part";
}

std::string describe(PoseRelation r) {
  switch (r) {
    case PoseRelation::TransPart: return "translation part";
    case PoseRelation::AngleDeg: return "rotation angle in degrees";
    case PoseRelation::AngleRad: return "rotation angle in radians";
    case PoseRelation::RotPart: return "rotation part";
    case PoseRelation::Full: return "full transformation";
  }
  return "";
}

std::string unitOf(PoseRelation r) {
  switch (r) {
    case PoseRelation::TransPart: return "m";
    case PoseRelation::AngleDeg: return "deg";
    case PoseRelation::AngleRad: return "rad";
    case PoseRelation::RotPart:
    case PoseRelation::Full: return "unit-less";
  }
  return "";
}

void EvalOptions::check() const {
  requireOption(std::isfinite(max_diff_s) && max_diff_s >= 0.0 && max_diff_s < 1e6, "eval.max_diff_s",
                "must be a finite number >= 0 (seconds)");
  requireOption(std::isfinite(offset_s) && std::abs(offset_s) < 1e9, "eval.offset_s",
                "must be a finite number of seconds");
  requireOption(n_to_align == -1 || n_to_align >= 1, "eval.n_to_align", "must be -1 (all) or >= 1");
  requireOption(!(align && align_origin), "eval.align_origin", "cannot be combined with align");
  requireOption(!(correct_scale && align_origin), "eval.align_origin", "cannot be combined with correct_scale");
  requireOption(delta_unit == "f" || delta_unit == "m" || delta_unit == "d" || delta_unit == "r", "eval.delta_unit",
                "must be f (frames), m (metres), d (degrees) or r (radians)");
  if (delta_unit == "f")
    requireOption(delta >= 1 && delta <= 1e9 && delta == std::floor(delta), "eval.delta",
                  "must be an integer >= 1 for frames");
  else if (delta_unit == "m")
    requireOption(std::isfinite(delta) && delta > 0, "eval.delta", "must be > 0 (metres)");
  else
    requireOption(std::isfinite(delta) && delta > 0 && delta <= (delta_unit == "d" ? 180.0 : M_PI), "eval.delta",
                  delta_unit == "d" ? "must be in (0, 180] degrees" : "must be in (0, pi] radians");
  requireOption(std::isfinite(rel_delta_tol) && rel_delta_tol >= 0, "eval.rel_delta_tol", "must be >= 0");
  requireOption(project_to_plane.empty() || project_to_plane == "xy" || project_to_plane == "xz" ||
                    project_to_plane == "yz",
                "eval.project_to_plane", "must be empty, xy, xz or yz");
  parsePoseRelation(pose_relation);
}

double evoSeconds(int64_t t_ns) {
  // The double nearest to the exact decimal value t_ns * 1e-9, i.e. what parsing the seconds text
  // gives (from_chars rounds correctly).
  const bool neg = t_ns < 0;
  const uint64_t mag = neg ? static_cast<uint64_t>(-(t_ns + 1)) + 1u : static_cast<uint64_t>(t_ns);
  const std::string text = fmt::format("{}{}.{:09d}", neg ? "-" : "", mag / 1000000000u, mag % 1000000000u);
  double v = 0.0;
  std::from_chars(text.data(), text.data() + text.size(), v);
  return v;
}

Association associate(const Trajectory& ref, const Trajectory& est, double max_diff_s, double offset_s) {
  if (ref.empty() || est.empty()) throw InputError("association: a trajectory is empty");
  Association a;
  if (ref.by_index || est.by_index) {
    if (ref.size() != est.size())
      throw InputError(fmt::format("association by index (KITTI): the reference has {} poses, the estimate {}",
                                   ref.size(), est.size()));
    for (size_t i = 0; i < ref.size(); ++i) {
      a.ref_idx.push_back(i);
      a.est_idx.push_back(i);
    }
    return a;
  }
  // evo compares timestamps as doubles parsed from the files' decimal seconds; near-ties (common:
  // files with 4-6 decimals) are decided by that rounding, so the comparison is done the same way.
  const bool est_longer = est.size() > ref.size();
  const std::vector<int64_t>& short_ns = est_longer ? ref.t_ns : est.t_ns;
  const std::vector<int64_t>& long_ns = est_longer ? est.t_ns : ref.t_ns;
  // The offset belongs to the estimate: evo adds it to the long stamps when the estimate is the
  // longer one, and otherwise subtracts it from the (reference) long stamps.
  const double long_shift = est_longer ? offset_s : -offset_s;
  std::vector<double> longt(long_ns.size());
  for (size_t k = 0; k < long_ns.size(); ++k) longt[k] = evoSeconds(long_ns[k]) + long_shift;
  std::vector<size_t>& short_idx = est_longer ? a.ref_idx : a.est_idx;
  std::vector<size_t>& long_idx = est_longer ? a.est_idx : a.ref_idx;
  const bool sorted = std::is_sorted(longt.begin(), longt.end());
  for (size_t i = 0; i < short_ns.size(); ++i) {
    const double s = evoSeconds(short_ns[i]);
    if (!sorted) {  // trajectories built in code may be unordered: evo's plain scan
      size_t best = 0;
      for (size_t k = 1; k < longt.size(); ++k)
        if (std::abs(longt[k] - s) < std::abs(longt[best] - s)) best = k;
      if (std::abs(longt[best] - s) <= max_diff_s) {
        short_idx.push_back(i);
        long_idx.push_back(best);
      }
      continue;
    }
    const auto it = std::lower_bound(longt.begin(), longt.end(), s);
    size_t best = longt.size();
    double best_d = 0;
    if (it != longt.begin()) {
      best = static_cast<size_t>(it - longt.begin()) - 1;
      best_d = std::abs(longt[best] - s);
    }
    if (it != longt.end()) {
      const double d = std::abs(*it - s);
      if (best == longt.size() || d < best_d) {  // ties keep the earlier pose, as numpy's argmin
        best = static_cast<size_t>(it - longt.begin());
        best_d = d;
      }
    }
    // Repeated stamps: numpy's argmin returns the first of them.
    while (best > 0 && best < longt.size() && longt[best - 1] == longt[best]) --best;
    if (best_d <= max_diff_s) {
      short_idx.push_back(i);
      long_idx.push_back(best);
    }
  }
  if (a.size() == 0)
    throw InputError(fmt::format("association: no matching timestamps with max. time difference {} s and "
                                 "offset {} s (reference {:.3f}..{:.3f} s, estimate {:.3f}..{:.3f} s)",
                                 max_diff_s, offset_s, nsToSec(ref.t_ns.front()), nsToSec(ref.t_ns.back()),
                                 nsToSec(est.t_ns.front()), nsToSec(est.t_ns.back())));
  return a;
}

Trajectory select(const Trajectory& traj, const std::vector<size_t>& idx) {
  Trajectory out;
  out.by_index = traj.by_index;
  out.t_ns.reserve(idx.size());
  out.T_world_cam.reserve(idx.size());
  for (size_t i : idx) out.push_back(traj.t_ns.at(i), traj.T_world_cam.at(i));
  return out;
}

ErrorStats errorStats(const std::vector<double>& errors) {
  if (errors.empty()) throw std::invalid_argument("errorStats: no errors");
  ErrorStats s;
  s.count = errors.size();
  const double n = static_cast<double>(errors.size());
  double sum = 0.0, sse = 0.0;
  s.min = errors[0];
  s.max = errors[0];
  for (double e : errors) {
    sum += e;
    sse += e * e;
    s.min = std::min(s.min, e);
    s.max = std::max(s.max, e);
  }
  s.mean = sum / n;
  s.sse = sse;
  s.rmse = std::sqrt(sse / n);
  double var = 0.0;
  for (double e : errors) var += (e - s.mean) * (e - s.mean);
  s.std = std::sqrt(var / n);
  std::vector<double> sorted = errors;
  std::sort(sorted.begin(), sorted.end());
  const size_t m = sorted.size() / 2;
  s.median = sorted.size() % 2 ? sorted[m] : 0.5 * (sorted[m - 1] + sorted[m]);
  return s;
}

std::string alignmentTitle(const EvalOptions& o) {
  std::string t;
  if (o.align && !o.correct_scale) t = "with SE(3) Umeyama alignment";
  else if (o.align && o.correct_scale) t = "with Sim(3) Umeyama alignment";
  else if (o.correct_scale) t = "scale corrected";
  else if (!o.align_origin) t = "not aligned";
  if ((o.align || o.correct_scale) && o.n_to_align != -1) t += fmt::format(" (aligned poses: {})", o.n_to_align);
  if (o.align_origin) t = "with origin alignment";
  return t;
}

Alignment alignTrajectory(Trajectory& est, const Trajectory& ref, const EvalOptions& o) {
  if (est.size() != ref.size()) throw std::invalid_argument("alignTrajectory: trajectories differ in length");
  if (o.align && o.align_origin) throw InputError("alignment: align and align_origin cannot be combined");
  Alignment res;
  if (est.empty()) return res;
  if (o.align || o.correct_scale) {
    const size_t n = o.n_to_align < 0 ? est.size() : std::min(est.size(), static_cast<size_t>(o.n_to_align));
    std::vector<Vec3> a(n), b(n);
    for (size_t i = 0; i < n; ++i) {
      a[i] = est.T_world_cam[i].translation();
      b[i] = ref.T_world_cam[i].translation();
    }
    const UmeyamaResult u = umeyamaAlignment(a, b, o.correct_scale);
    if (!o.align) {
      // Scale only: translations scaled, rotations untouched (evo's correct_only_scale).
      res.S_ref_est = Sim3(Quat::Identity(), Vec3::Zero(), u.S_b_a.scale());
    } else {
      res.S_ref_est = u.S_b_a;
      res.degenerate = u.degenerate;
    }
  } else if (o.align_origin) {
    const SE3 T = ref.T_world_cam.front() * est.T_world_cam.front().inverse();
    res.S_ref_est = Sim3(T, 1.0);
  } else {
    return res;
  }
  const Sim3& S = res.S_ref_est;
  for (SE3& T : est.T_world_cam) T = SE3(S.quat() * T.quat(), S * T.translation());
  return res;
}

void projectToPlane(Trajectory& traj, const std::string& plane) {
  int null_dim;
  if (plane == "xy") null_dim = 2;
  else if (plane == "xz") null_dim = 1;
  else if (plane == "yz") null_dim = 0;
  else throw InputError("projection plane '" + plane + "': expected xy, xz or yz");
  const double eps = 4.0 * std::numeric_limits<double>::epsilon();
  for (SE3& T : traj.T_world_cam) {
    const Mat3 M = T.rotation();
    // static-xyz Euler angles (R = Rz(az) Ry(ay) Rx(ax)), as transformations.euler_from_matrix
    const double cy = std::sqrt(M(0, 0) * M(0, 0) + M(1, 0) * M(1, 0));
    double ax, ay, az;
    if (cy > eps) {
      ax = std::atan2(M(2, 1), M(2, 2));
      ay = std::atan2(-M(2, 0), cy);
      az = std::atan2(M(1, 0), M(0, 0));
    } else {
      ax = std::atan2(-M(1, 2), M(1, 1));
      ay = std::atan2(-M(2, 0), cy);
      az = 0.0;
    }
    const double angle = null_dim == 0 ? ax : (null_dim == 1 ? ay : az);
    Vec3 t = T.translation();
    t[null_dim] = 0.0;
    T = SE3(so3Exp(angle * Vec3::Unit(null_dim)), t);
  }
}

double poseError(const SE3& E, PoseRelation relation) {
  switch (relation) {
    case PoseRelation::TransPart: return E.translation().norm();
    case PoseRelation::AngleRad: return so3Log(E.quat()).norm();
    case PoseRelation::AngleDeg: return so3Log(E.quat()).norm() * (180.0 / M_PI);
    case PoseRelation::RotPart: return (E.rotation() - Mat3::Identity()).norm();
    case PoseRelation::Full: return (E.matrix() - Mat4::Identity()).norm();
  }
  return 0.0;
}

namespace {
std::string metricTitle(const std::string& name, PoseRelation r) {
  return fmt::format("{} w.r.t. {} ({})", name, describe(r), unitOf(r));
}
}  // namespace

MetricResult computeApe(const Trajectory& ref, const Trajectory& est, PoseRelation relation) {
  if (ref.size() != est.size()) throw std::invalid_argument("computeApe: trajectories differ in length");
  if (ref.empty()) throw InputError("APE: no poses");
  MetricResult m;
  m.name = "APE";
  m.title = metricTitle("APE", relation);
  m.unit = unitOf(relation);
  m.errors.reserve(ref.size());
  for (size_t i = 0; i < ref.size(); ++i) {
    const SE3& P = est.T_world_cam[i];
    const SE3& Q = ref.T_world_cam[i];
    // evo measures the translation part as |p_est - p_ref| (the same as |t(P^-1 Q)|).
    const double e = relation == PoseRelation::TransPart ? (P.translation() - Q.translation()).norm()
                                                         : poseError(P.inverse() * Q, relation);
    m.errors.push_back(e);
    m.t_ns.push_back(est.t_ns[i]);
  }
  m.stats = errorStats(m.errors);
  return m;
}

IndexPairs rpePairsByFrames(size_t n, int delta, bool all_pairs) {
  IndexPairs pairs;
  if (delta < 1) return pairs;
  const size_t d = static_cast<size_t>(delta);
  const size_t step = all_pairs ? 1 : d;
  for (size_t i = 0; i + d < n; i += step) pairs.emplace_back(i, i + d);
  return pairs;
}

IndexPairs rpePairsByPath(const Trajectory& traj, double delta_m, double tol_m, bool all_pairs) {
  IndexPairs pairs;
  const size_t n = traj.size();
  if (n < 2) return pairs;
  const auto pos = [&](size_t i) -> const Vec3& { return traj.T_world_cam[i].translation(); };
  if (!all_pairs) {
    std::vector<size_t> ids;
    double path = 0.0;
    for (size_t i = 0; i < n; ++i) {
      if (i > 0) path += (pos(i) - pos(i - 1)).norm();
      if (path >= delta_m) {
        ids.push_back(i);
        path = 0.0;
      }
    }
    for (size_t k = 0; k + 1 < ids.size(); ++k) pairs.emplace_back(ids[k], ids[k + 1]);
    return pairs;
  }
  std::vector<double> dist(n, 0.0);  // accumulated path, summed in order as numpy's cumsum
  for (size_t i = 1; i < n; ++i) dist[i] = dist[i - 1] + (pos(i - 1) - pos(i)).norm();
  for (size_t i = 0; i + 1 < n; ++i) {
    // nearest j > i to path delta_m from i; ties and repeated distances keep the first (argmin)
    const auto from_here = [&](size_t j) { return dist[j] - dist[i]; };
    size_t lo = i + 1, hi = n;  // first j with from_here(j) >= delta_m
    while (lo < hi) {
      const size_t mid = lo + (hi - lo) / 2;
      if (from_here(mid) < delta_m) lo = mid + 1;
      else hi = mid;
    }
    size_t best = n;
    double best_d = 0.0;
    if (lo > i + 1) {
      best = lo - 1;
      best_d = std::abs(from_here(best) - delta_m);
    }
    if (lo < n) {
      const double d = std::abs(from_here(lo) - delta_m);
      if (best == n || d < best_d) {
        best = lo;
        best_d = d;
      }
    }
    while (best > i + 1 && from_here(best - 1) == from_here(best)) --best;
    if (best_d > tol_m) continue;
    pairs.emplace_back(i, best);
  }
  return pairs;
}

IndexPairs rpePairsByAngle(const Trajectory& traj, double delta_rad, double tol_rad, bool all_pairs) {
  IndexPairs pairs;
  const size_t n = traj.size();
  const auto angle = [&](size_t i, size_t j) {
    return so3Log(traj.T_world_cam[i].quat().conjugate() * traj.T_world_cam[j].quat()).norm();
  };
  if (all_pairs) {
    const double lo = delta_rad - tol_rad, hi = delta_rad + tol_rad;
    for (size_t i = 0; i + 1 < n; ++i)
      for (size_t j = i + 1; j < n; ++j) {
        const double a = angle(i, j);
        if (lo <= a && a <= hi) pairs.emplace_back(i, j);
      }
    return pairs;
  }
  double accumulated = 0.0;
  size_t start = 0;
  for (size_t i = 0; i + 1 < n; ++i) {
    accumulated += angle(i, i + 1);
    if (accumulated >= delta_rad) {
      pairs.emplace_back(start, i + 1);
      accumulated = 0.0;
      start = i + 1;
    }
  }
  return pairs;
}

MetricResult computeRpe(const Trajectory& ref, const Trajectory& est, PoseRelation relation,
                        const IndexPairs& pairs, const std::string& what) {
  if (ref.size() != est.size()) throw std::invalid_argument("computeRpe: trajectories differ in length");
  MetricResult m;
  m.name = "RPE";
  m.title = metricTitle("RPE", relation) + "\n" + what;
  m.unit = unitOf(relation);
  for (const auto& [i, j] : pairs) {
    const SE3 Q_rel = ref.T_world_cam.at(i).inverse() * ref.T_world_cam.at(j);
    const SE3 P_rel = est.T_world_cam.at(i).inverse() * est.T_world_cam.at(j);
    m.errors.push_back(poseError(Q_rel.inverse() * P_rel, relation));
    m.t_ns.push_back(est.t_ns[j]);
  }
  if (m.errors.empty())
    throw InputError(fmt::format("RPE: no pairs among {} associated poses ({})", ref.size(), what));
  m.stats = errorStats(m.errors);
  return m;
}

MetricResult computeRpe(const Trajectory& ref, const Trajectory& est, PoseRelation relation, int delta,
                        bool all_pairs) {
  if (delta < 1) throw InputError("RPE: delta must be >= 1");
  return computeRpe(ref, est, relation, rpePairsByFrames(ref.size(), delta, all_pairs),
                    fmt::format("for delta = {} (frames) using {} pairs", delta, all_pairs ? "all" : "consecutive"));
}

IndexPairs rpePairs(const Trajectory& ref, const Trajectory& est, const EvalOptions& o) {
  const Trajectory& base = o.pairs_from_reference ? ref : est;
  if (o.delta_unit == "m") return rpePairsByPath(base, o.delta, o.delta * o.rel_delta_tol, o.all_pairs);
  if (o.delta_unit == "d" || o.delta_unit == "r") {
    const double k = o.delta_unit == "d" ? M_PI / 180.0 : 1.0;
    return rpePairsByAngle(base, o.delta * k, o.delta * o.rel_delta_tol * k, o.all_pairs);
  }
  return rpePairsByFrames(est.size(), static_cast<int>(o.delta), o.all_pairs);
}

EvalResult evaluate(const Trajectory& ref, const Trajectory& est, const EvalOptions& options, bool with_rpe) {
  options.check();
  const PoseRelation rel = parsePoseRelation(options.pose_relation);
  EvalResult r;
  r.ref_poses = ref.size();
  r.est_poses = est.size();
  r.association = associate(ref, est, options.max_diff_s, options.offset_s);
  r.ref_matched = select(ref, r.association.ref_idx);
  r.est_aligned = select(est, r.association.est_idx);
  r.alignment = alignTrajectory(r.est_aligned, r.ref_matched, options);
  if (!options.project_to_plane.empty()) {
    projectToPlane(r.ref_matched, options.project_to_plane);
    projectToPlane(r.est_aligned, options.project_to_plane);
  }
  const std::string suffix = "\n(" + alignmentTitle(options) + ")" +
                             (options.project_to_plane.empty() ? std::string()
                                                               : "\n(projected to " + options.project_to_plane + " plane)");
  r.ape = computeApe(r.ref_matched, r.est_aligned, rel);
  r.ape.title += suffix;
  r.rpe.name = "RPE";
  if (!with_rpe) return r;
  const IndexPairs pairs = rpePairs(r.ref_matched, r.est_aligned, options);
  const char* unit_name = options.delta_unit == "m"   ? "m"
                          : options.delta_unit == "d" ? "deg"
                          : options.delta_unit == "r" ? "rad"
                                                      : "frames";
  const std::string what =
      fmt::format("for delta = {} ({}) using {} pairs{}", options.delta, unit_name,
                  options.all_pairs ? "all" : "consecutive",
                  options.pairs_from_reference && options.delta_unit != "f" ? " (from the reference)" : "");
  if (!pairs.empty()) {
    r.rpe = computeRpe(r.ref_matched, r.est_aligned, rel, pairs, what);
    r.rpe.title += suffix;
  } else {
    r.rpe.name = "RPE";
    r.rpe.unit = unitOf(rel);
    r.rpe.title = "RPE: no pairs " + what + " among " + std::to_string(r.ref_matched.size()) + " associated poses";
  }
  return r;
}

double pathLength(const Trajectory& traj) {
  double len = 0;
  for (size_t i = 1; i < traj.size(); ++i)
    len += (traj.T_world_cam[i].translation() - traj.T_world_cam[i - 1].translation()).norm();
  return len;
}

}  // namespace dsmloop
