// Loop-candidate verification: ORB matching with orientation check, two-way PnP RANSAC with the
// scale from the depths, matching by projection, then the robust refinement (sim3_refine_ceres.cpp).
#include "dsmloop/loop/sim3_verify.h"

#include "dsmloop/util/stats.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <random>

#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace dsmloop {

void Sim3VerifyOptions::check() const {
  orb.check();
  refine.check();
  requireOption(orientation_bins >= 0 && orientation_bins <= 360, "sim3_verify.orientation_bins", "must be in [0, 360]");
  requireOption(orientation_keep_bins >= 1, "sim3_verify.orientation_keep_bins", "must be >= 1");
  requireOption(std::isfinite(orientation_min_share) && orientation_min_share >= 0 && orientation_min_share <= 1,
                "sim3_verify.orientation_min_share", "must be in [0, 1]");
  requireOption(min_orb_matches >= 3, "sim3_verify.min_orb_matches", "must be >= 3");
  requireOption(pnp_min_inliers >= 4, "sim3_verify.pnp_min_inliers", "must be >= 4 (P3P plus one check)");
  requireOption(pnp_iterations >= 1, "sim3_verify.pnp_iterations", "must be >= 1");
  requireOption(std::isfinite(pnp_inlier_px) && pnp_inlier_px > 0, "sim3_verify.pnp_inlier_px", "must be > 0");
  requireOption(std::isfinite(max_rotation_disagreement_deg) && max_rotation_disagreement_deg > 0,
                "sim3_verify.max_rotation_disagreement_deg", "must be > 0");
  requireOption(min_scale_pairs >= 1, "sim3_verify.min_scale_pairs", "must be >= 1");
  requireOption(std::isfinite(max_scale_spread) && max_scale_spread > 0, "sim3_verify.max_scale_spread", "must be > 0");
  requireOption(std::isfinite(min_scale) && std::isfinite(max_scale) && min_scale > 0 && min_scale < max_scale,
                "sim3_verify.min_scale/max_scale", "need 0 < min_scale < max_scale");
  requireOption(std::isfinite(projection_radius_px) && projection_radius_px > 0, "sim3_verify.projection_radius_px",
                "must be > 0");
  requireOption(projection_max_distance >= 0 && projection_max_distance <= 256, "sim3_verify.projection_max_distance",
                "must be in [0, 256]");
  requireOption(std::isfinite(projection_ratio) && projection_ratio > 0 && projection_ratio <= 1,
                "sim3_verify.projection_ratio", "must be in (0, 1]");
  requireOption(min_inliers >= 3, "sim3_verify.min_inliers", "must be >= 3");
  requireOption(std::isfinite(max_mean_residual_px) && max_mean_residual_px > 0, "sim3_verify.max_mean_residual_px",
                "must be > 0");
}

namespace {

bool validCamera(const PinholeCamera& c) {
  return c.width > 0 && c.height > 0 && std::isfinite(c.fx) && std::isfinite(c.fy) && c.fx > 0 && c.fy > 0 &&
         std::isfinite(c.cx) && std::isfinite(c.cy);
}

bool validView(const LoopView& v) {
  const size_t n = v.px.size();
  if (n == 0 || !validCamera(v.camera)) return false;
  if (v.descriptors.size() != n || v.angle_deg.size() != n || v.idepth.size() != n) return false;
  for (size_t i = 0; i < n; ++i) {
    if (!v.px[i].allFinite() || !std::isfinite(v.angle_deg[i])) return false;
    if (!std::isfinite(v.idepth[i]) || v.idepth[i] < 0) return false;
  }
  return true;
}

/// Keeps the matches whose orientation difference falls into one of the dominant histogram bins.
std::vector<DescriptorMatch> orientationFilter(const std::vector<DescriptorMatch>& in, const LoopView& q,
                                               const LoopView& m, const Sim3VerifyOptions& o) {
  if (o.orientation_bins == 0 || in.empty()) return in;
  const int bins = o.orientation_bins;
  std::vector<int> bin_of(in.size());
  std::vector<int> count(static_cast<size_t>(bins), 0);
  for (size_t k = 0; k < in.size(); ++k) {
    double d = std::fmod(static_cast<double>(q.angle_deg[in[k].a]) - m.angle_deg[in[k].b], 360.0);
    if (d < 0) d += 360.0;
    const int b = static_cast<int>(std::lround(d * bins / 360.0)) % bins;
    bin_of[k] = b;
    ++count[static_cast<size_t>(b)];
  }
  std::vector<int> order(static_cast<size_t>(bins));
  for (int b = 0; b < bins; ++b) order[static_cast<size_t>(b)] = b;
  std::stable_sort(order.begin(), order.end(),
                   [&](int x, int y) { return count[static_cast<size_t>(x)] > count[static_cast<size_t>(y)]; });
  std::vector<bool> keep(static_cast<size_t>(bins), false);
  const int top = count[static_cast<size_t>(order[0])];
  for (int r = 0; r < std::min(o.orientation_keep_bins, bins); ++r) {
    const int c = count[static_cast<size_t>(order[static_cast<size_t>(r)])];
    if (c > 0 && (r == 0 || c >= o.orientation_min_share * top)) keep[static_cast<size_t>(order[static_cast<size_t>(r)])] = true;
  }
  std::vector<DescriptorMatch> out;
  for (size_t k = 0; k < in.size(); ++k)
    if (keep[static_cast<size_t>(bin_of[k])]) out.push_back(in[k]);
  return out;
}

struct PnpResult {
  bool ok = false;
  SE3 T_cam_obj;             ///< object frame (points) -> camera frame (pixels)
  std::vector<int> inliers;  ///< indices into the correspondence list
};

std::vector<int> countInliers(const Mat3& R, const Vec3& t, const std::vector<Vec3>& X, const std::vector<Vec2>& uv,
                              const PinholeCamera& cam, double gate_sq) {
  std::vector<int> in;
  for (size_t i = 0; i < X.size(); ++i) {
    const Vec3 p = R * X[i] + t;
    if (p.z() <= 1e-9) continue;
    if ((cam.project(p) - uv[i]).squaredNorm() <= gate_sq) in.push_back(static_cast<int>(i));
  }
  return in;
}

/// P3P RANSAC (own sampling with the caller's RNG, so deterministic) and an iterative refinement
/// on the inliers, twice.
PnpResult pnpRansac(const std::vector<Vec3>& X, const std::vector<Vec2>& uv, const PinholeCamera& cam,
                    const Sim3VerifyOptions& o, std::mt19937_64& rng) {
  PnpResult best;
  const size_t n = X.size();
  if (n < 4) return best;
  const cv::Mat K = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
  const double gate_sq = o.pnp_inlier_px * o.pnp_inlier_px;
  Mat3 best_R = Mat3::Identity();
  Vec3 best_t = Vec3::Zero();
  int needed = o.pnp_iterations;
  for (int it = 0; it < needed && it < o.pnp_iterations; ++it) {
    std::array<size_t, 3> s{};
    s[0] = rng() % n;
    do { s[1] = rng() % n; } while (s[1] == s[0]);
    do { s[2] = rng() % n; } while (s[2] == s[0] || s[2] == s[1]);
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (size_t k : s) {
      obj.emplace_back(X[k].x(), X[k].y(), X[k].z());
      img.emplace_back(uv[k].x(), uv[k].y());
    }
    std::vector<cv::Mat> rvecs, tvecs;
    int sols = 0;
    try {
      sols = cv::solveP3P(obj, img, K, cv::noArray(), rvecs, tvecs, cv::SOLVEPNP_AP3P);
    } catch (const cv::Exception&) {
      continue;  // degenerate sample
    }
    for (int k = 0; k < sols; ++k) {
      cv::Mat Rcv;
      cv::Rodrigues(rvecs[static_cast<size_t>(k)], Rcv);
      Mat3 R;
      Vec3 t;
      cv::cv2eigen(Rcv, R);
      cv::cv2eigen(tvecs[static_cast<size_t>(k)], t);
      if (!R.allFinite() || !t.allFinite()) continue;
      std::vector<int> in = countInliers(R, t, X, uv, cam, gate_sq);
      if (in.size() > best.inliers.size()) {
        best.inliers = std::move(in);
        best_R = R;
        best_t = t;
        // Adaptive stop at 99.9 % confidence of an all-inlier sample.
        const double w = static_cast<double>(best.inliers.size()) / static_cast<double>(n);
        const double p3 = w * w * w;
        if (p3 >= 1.0 - 1e-12) needed = it + 1;
        else needed = std::min(o.pnp_iterations, static_cast<int>(std::ceil(std::log(1e-3) / std::log(1.0 - p3))));
      }
    }
  }
  if (static_cast<int>(best.inliers.size()) < std::max(4, o.pnp_min_inliers)) return best;
  // Refine (Levenberg-Marquardt on the reprojection error of the inliers), recount, twice.
  for (int round = 0; round < 2; ++round) {
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    for (int i : best.inliers) {
      obj.emplace_back(X[static_cast<size_t>(i)].x(), X[static_cast<size_t>(i)].y(), X[static_cast<size_t>(i)].z());
      img.emplace_back(uv[static_cast<size_t>(i)].x(), uv[static_cast<size_t>(i)].y());
    }
    cv::Mat Rcv, rvec, tvec;
    cv::eigen2cv(best_R, Rcv);
    cv::Rodrigues(Rcv, rvec);
    cv::eigen2cv(best_t, tvec);
    bool solved = false;
    try {
      solved = cv::solvePnP(obj, img, K, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    } catch (const cv::Exception&) {
      solved = false;
    }
    if (!solved) break;
    cv::Rodrigues(rvec, Rcv);
    Mat3 R;
    Vec3 t;
    cv::cv2eigen(Rcv, R);
    cv::cv2eigen(tvec, t);
    if (!R.allFinite() || !t.allFinite()) break;
    std::vector<int> in = countInliers(R, t, X, uv, cam, gate_sq);
    if (in.size() < best.inliers.size()) break;  // keep the RANSAC pose
    best.inliers = std::move(in);
    best_R = R;
    best_t = t;
  }
  best.T_cam_obj = SE3(best_R, best_t);
  best.ok = static_cast<int>(best.inliers.size()) >= o.pnp_min_inliers;
  return best;
}

/// Corners bucketed into square cells, for radius searches.
class CornerGrid {
 public:
  CornerGrid(const LoopView& v, double cell) : cell_(cell) {
    cols_ = std::max(1, static_cast<int>(std::ceil(v.camera.width / cell)) + 1);
    rows_ = std::max(1, static_cast<int>(std::ceil(v.camera.height / cell)) + 1);
    cells_.resize(static_cast<size_t>(cols_ * rows_));
    for (size_t i = 0; i < v.px.size(); ++i) {
      const int cx = std::clamp(static_cast<int>(v.px[i].x() / cell_), 0, cols_ - 1);
      const int cy = std::clamp(static_cast<int>(v.px[i].y() / cell_), 0, rows_ - 1);
      cells_[static_cast<size_t>(cy * cols_ + cx)].push_back(static_cast<int>(i));
    }
  }
  template <class F>
  void forEachNear(const Vec2& uv, double r, F&& f) const {
    const int x0 = std::clamp(static_cast<int>(std::floor((uv.x() - r) / cell_)), 0, cols_ - 1);
    const int x1 = std::clamp(static_cast<int>(std::floor((uv.x() + r) / cell_)), 0, cols_ - 1);
    const int y0 = std::clamp(static_cast<int>(std::floor((uv.y() - r) / cell_)), 0, rows_ - 1);
    const int y1 = std::clamp(static_cast<int>(std::floor((uv.y() + r) / cell_)), 0, rows_ - 1);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x)
        for (int i : cells_[static_cast<size_t>(y * cols_ + x)]) f(i);
  }

 private:
  double cell_;
  int cols_ = 1, rows_ = 1;
  std::vector<std::vector<int>> cells_;
};

struct Candidate {
  int q = 0, m = 0, distance = 0;
};

/// For every corner of `from` with depth: its projection through `S_to_from` into `to`, the best
/// descriptor within the radius (ratio test against the second best). Appends (query, match) pairs.
void searchByProjection(const LoopView& from, const LoopView& to, const CornerGrid& grid_to, const Sim3& S_to_from,
                        bool from_is_query, const Sim3VerifyOptions& o, std::vector<Candidate>& out) {
  const double r2 = o.projection_radius_px * o.projection_radius_px;
  for (size_t i = 0; i < from.size(); ++i) {
    if (from.idepth[i] <= 0) continue;
    const Vec3 p = S_to_from * from.point(i);
    if (p.z() <= 1e-9) continue;
    const Vec2 uv = to.camera.project(p);
    if (!uv.allFinite() || !to.camera.inImage(uv)) continue;
    int d1 = INT_MAX, d2 = INT_MAX, best = -1;
    grid_to.forEachNear(uv, o.projection_radius_px, [&](int j) {
      if ((to.px[static_cast<size_t>(j)] - uv).squaredNorm() > r2) return;
      const int d = hammingDistance(from.descriptors[i], to.descriptors[static_cast<size_t>(j)]);
      if (d < d1 || (d == d1 && j < best)) {
        if (best != j) d2 = d1;
        d1 = d;
        best = j;
      } else if (d < d2) {
        d2 = d;
      }
    });
    if (best < 0 || d1 > o.projection_max_distance) continue;
    if (o.projection_ratio < 1 && d2 != INT_MAX && static_cast<double>(d1) >= o.projection_ratio * d2) continue;
    const int fi = static_cast<int>(i);
    out.push_back(from_is_query ? Candidate{fi, best, d1} : Candidate{best, fi, d1});
  }
}

}  // namespace

Sim3VerifyResult verifyLoop(const LoopView& query, const LoopView& match, const Sim3VerifyOptions& options,
                            uint64_t seed) {
  options.check();
  Sim3VerifyResult res;
  auto reject = [&res](const char* why) {
    res.accepted = false;
    res.reason = why;
    res.scale = res.S_match_query.scale();
    return res;
  };
  if (!validView(query) || !validView(match)) return reject("bad_input");

  // (1) Descriptor matches through the direct index, then orientation consistency.
  const std::vector<DescriptorMatch> matches = orientationFilter(
      matchByFeatureVector(query.features, query.descriptors, match.features, match.descriptors, options.orb), query,
      match, options);
  res.orb_matches = static_cast<int>(matches.size());
  if (res.orb_matches < options.min_orb_matches) return reject("few_matches");

  // (2) PnP both ways. Query points (query map units) -> match pixels gives T_match_query with
  // the translation in query units; match points -> query pixels gives T_query_match in match units.
  std::mt19937_64 rng(seed);
  std::vector<Vec3> Xq, Xm;
  std::vector<Vec2> uv_m, uv_q;
  std::vector<size_t> idx_q, idx_m;  // match indices (into `matches`) of the two lists
  for (size_t k = 0; k < matches.size(); ++k) {
    const size_t a = matches[k].a, b = matches[k].b;
    if (query.idepth[a] > 0) {
      Xq.push_back(query.point(a));
      uv_m.push_back(match.px[b]);
      idx_q.push_back(k);
    }
    if (match.idepth[b] > 0) {
      Xm.push_back(match.point(b));
      uv_q.push_back(query.px[a]);
      idx_m.push_back(k);
    }
  }
  const bool try_q = static_cast<int>(Xq.size()) >= options.pnp_min_inliers;
  const bool try_m = static_cast<int>(Xm.size()) >= options.pnp_min_inliers;
  if (!try_q && !try_m) return reject("few_depths");
  PnpResult pq, pm;
  if (try_q) {
    pq = pnpRansac(Xq, uv_m, match.camera, options, rng);
    res.pnp_inliers_query = static_cast<int>(pq.inliers.size());
    if (!pq.ok) return reject("pnp_query");
  }
  if (try_m) {
    pm = pnpRansac(Xm, uv_q, query.camera, options, rng);
    res.pnp_inliers_match = static_cast<int>(pm.inliers.size());
    if (!pm.ok) return reject("pnp_match");
  }
  const SE3 T_match_query_pq = pq.T_cam_obj;           // translation in query units
  const SE3 T_match_query_pm = pm.T_cam_obj.inverse(); // translation in match units
  if (try_q && try_m) {
    const Quat dq = T_match_query_pq.quat() * T_match_query_pm.quat().conjugate();
    res.rotation_disagreement_deg = so3Log(dq).norm() * 180.0 / M_PI;
    if (res.rotation_disagreement_deg > options.max_rotation_disagreement_deg) return reject("rotation");
  }
  // Scale: depth in the match map over depth in the query map, each point's two depths compared
  // in the same camera (match camera through pq, query camera through pm).
  std::vector<double> ratios;
  if (try_q)
    for (int i : pq.inliers) {
      const DescriptorMatch& mt = matches[idx_q[static_cast<size_t>(i)]];
      if (match.idepth[mt.b] <= 0) continue;
      const double z_query_units = (T_match_query_pq * Xq[static_cast<size_t>(i)]).z();
      if (z_query_units > 1e-9) ratios.push_back(match.point(mt.b).z() / z_query_units);
    }
  if (try_m)
    for (int i : pm.inliers) {
      const DescriptorMatch& mt = matches[idx_m[static_cast<size_t>(i)]];
      if (query.idepth[mt.a] <= 0) continue;
      const double z_match_units = (pm.T_cam_obj * Xm[static_cast<size_t>(i)]).z();
      if (z_match_units > 1e-9) ratios.push_back(z_match_units / query.point(mt.a).z());
    }
  // The initial Sim(3) from the PnP with more inliers (the scale fixes the query-unit translation).
  const bool use_q = try_q && (!try_m || pq.inliers.size() >= pm.inliers.size());
  if (static_cast<int>(ratios.size()) < options.min_scale_pairs) {
    res.S_match_query = Sim3(use_q ? T_match_query_pq : T_match_query_pm, 1.0);
    return reject("scale");
  }
  const double s = median(ratios);
  std::vector<double> dev;
  for (double r : ratios) dev.push_back(std::abs(r - s));
  const double spread = median(dev) / s;
  res.S_match_query = use_q ? Sim3(T_match_query_pq.quat(), s * T_match_query_pq.translation(), s)
                            : Sim3(T_match_query_pm.quat(), T_match_query_pm.translation(), s);
  if (!(spread <= options.max_scale_spread) || s < options.min_scale || s > options.max_scale) return reject("scale");

  // (3) More matches by projection, both ways; unique in both indices, best descriptor first.
  std::vector<Candidate> cand;
  {
    const double cell = std::max(8.0, options.projection_radius_px);
    const CornerGrid grid_m(match, cell), grid_q(query, cell);
    searchByProjection(query, match, grid_m, res.S_match_query, true, options, cand);
    searchByProjection(match, query, grid_q, res.S_match_query.inverse(), false, options, cand);
  }
  std::sort(cand.begin(), cand.end(), [](const Candidate& x, const Candidate& y) {
    return x.distance != y.distance ? x.distance < y.distance : (x.q != y.q ? x.q < y.q : x.m < y.m);
  });
  std::vector<bool> used_q(query.size(), false), used_m(match.size(), false);
  std::vector<std::pair<int, int>> pairs;
  for (const Candidate& c : cand) {
    if (used_q[static_cast<size_t>(c.q)] || used_m[static_cast<size_t>(c.m)]) continue;
    used_q[static_cast<size_t>(c.q)] = used_m[static_cast<size_t>(c.m)] = true;
    pairs.emplace_back(c.q, c.m);
  }
  res.projection_matches = static_cast<int>(pairs.size());
  // The PnP inliers join where projection found nothing for their corners.
  auto addPnpInliers = [&](const PnpResult& p, const std::vector<size_t>& idx) {
    for (int i : p.inliers) {
      const DescriptorMatch& mt = matches[idx[static_cast<size_t>(i)]];
      if (used_q[mt.a] || used_m[mt.b]) continue;
      used_q[mt.a] = used_m[mt.b] = true;
      pairs.emplace_back(static_cast<int>(mt.a), static_cast<int>(mt.b));
    }
  };
  if (try_q) addPnpInliers(pq, idx_q);
  if (try_m) addPnpInliers(pm, idx_m);

  // (4) Robust refinement.
  std::vector<Sim3Correspondence> corr;
  corr.reserve(pairs.size());
  for (const auto& [a, b] : pairs)
    corr.push_back({query.px[static_cast<size_t>(a)], match.px[static_cast<size_t>(b)],
                    query.idepth[static_cast<size_t>(a)], match.idepth[static_cast<size_t>(b)]});
  const Sim3RefineResult ref =
      refineSim3(query.camera, match.camera, corr, res.S_match_query, options.refine);
  if (!ref.ok) return reject("refine");
  res.S_match_query = ref.S_match_query;
  res.sim3_inliers = ref.inliers;
  res.mean_residual_px = ref.mean_residual_px;
  for (size_t i = 0; i < pairs.size(); ++i)
    if (ref.inlier[i]) res.inliers.push_back(pairs[i]);
  std::sort(res.inliers.begin(), res.inliers.end());

  // (5) Acceptance.
  const double s_final = res.S_match_query.scale();
  if (!(s_final >= options.min_scale && s_final <= options.max_scale)) return reject("scale");
  if (res.sim3_inliers < options.min_inliers) return reject("few_inliers");
  if (res.mean_residual_px > options.max_mean_residual_px) return reject("residual");
  res.accepted = true;
  res.reason.clear();
  res.scale = s_final;
  return res;
}

}  // namespace dsmloop
