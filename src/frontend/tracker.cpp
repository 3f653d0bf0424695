#include "dsmloop/frontend/tracker.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace dsmloop {

namespace {
// Where a projected reference point is looked up at all (inside the bilinear lookup's margin):
// the residuals of evaluate() and the visible share of track() use the same test, so the
// inliers are a subset of the visible points.
template <class T>
bool insideLookup(T u, T v, int width, int height) {
  return u > T(1.1) && v > T(1.1) && u < static_cast<T>(width) - T(2.1) && v < static_cast<T>(height) - T(2.1);
}
}  // namespace

Tracker::Tracker(const PinholeCamera& camera, const TrackerOptions& options) : options_(options) {
  options_.check();
  for (int l = 0; l < options_.levels; ++l) cams_.push_back(camera.scaled(l));
}

void Tracker::setReference(const ImagePyramid* ref, const std::vector<ReferencePoint>& points) {
  ref_ = ref;
  levels_.assign(static_cast<size_t>(std::min(options_.levels, ref->levels())), {});
  // Level 0: the points themselves (evenly subsampled above max_points).
  std::vector<ReferencePoint> pts = points;
  if (static_cast<int>(pts.size()) > options_.max_points) {
    const double step = static_cast<double>(pts.size()) / options_.max_points;
    std::vector<ReferencePoint> sub;
    sub.reserve(static_cast<size_t>(options_.max_points));
    for (int i = 0; i < options_.max_points; ++i) sub.push_back(pts[static_cast<size_t>(i * step)]);
    pts.swap(sub);
  }
  for (size_t l = 0; l < levels_.size(); ++l) {
    const PinholeCamera& c = cams_[l];
    const PyramidLevel& L = ref->level(static_cast<int>(l));
    const float s = 1.0f / static_cast<float>(1 << l);
    // Bin points into pixels of this level; average inverse depth per pixel.
    std::map<int, std::pair<double, int>> bins;
    for (const ReferencePoint& p : pts) {
      const float ul = (p.u + 0.5f) * s - 0.5f, vl = (p.v + 0.5f) * s - 0.5f;
      const int iu = static_cast<int>(std::lround(ul)), iv = static_cast<int>(std::lround(vl));
      if (iu < 2 || iv < 2 || iu >= L.width - 2 || iv >= L.height - 2) continue;
      auto& b = bins[iv * L.width + iu];
      b.first += p.idepth;
      b.second += 1;
    }
    std::vector<LevelPoint>& out = levels_[l];
    out.reserve(bins.size());
    for (const auto& [key, b] : bins) {
      LevelPoint lp;
      lp.u = static_cast<float>(key % L.width);
      lp.v = static_cast<float>(key / L.width);
      lp.idepth = static_cast<float>(b.first / b.second);
      lp.ref_i = L.intensity(static_cast<int>(lp.u), static_cast<int>(lp.v));
      lp.ray = Eigen::Vector3f(static_cast<float>((lp.u - c.cx) / c.fx), static_cast<float>((lp.v - c.cy) / c.fy), 1.f);
      out.push_back(lp);
    }
  }
}

double Tracker::evaluate(const ImagePyramid& cur, int level, const SE3& T, double a, double b, const Robust& rob,
                         double cutoff, Eigen::Matrix<double, 8, 8>* H, Eigen::Matrix<double, 8, 1>* g,
                         int* n_in, int* n_total, double* sum_sq_in, std::vector<float>* residuals) const {
  const PinholeCamera& c = cams_[static_cast<size_t>(level)];
  const PyramidLevel& L = cur.level(level);
  const Eigen::Matrix3f R = T.rotation().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  const float ea = static_cast<float>(std::exp(a));
  const float fb = static_cast<float>(b);
  const float fx = static_cast<float>(c.fx), fy = static_cast<float>(c.fy);
  const float cx = static_cast<float>(c.cx), cy = static_cast<float>(c.cy);
  // Accumulate in float blocks for speed, flush into double every 256 points.
  Eigen::Matrix<float, 8, 8> Hf = Eigen::Matrix<float, 8, 8>::Zero();
  Eigen::Matrix<float, 8, 1> gf = Eigen::Matrix<float, 8, 1>::Zero();
  if (H) H->setZero();
  if (g) g->setZero();
  double energy = 0;
  int inl = 0, tot = 0, cnt = 0;
  double ssq = 0;
  const float huber = static_cast<float>(rob.huber);
  // The energy of a residual that is not fitted (outside the image, beyond the cutoff, or beyond
  // the t's threshold): the robust energy at the cut, so the energy is continuous in the residual.
  const double cut = rob.tdist ? std::min(rob.threshold, cutoff) : cutoff;
  const double out_energy = rob.tdist ? rob.t.energy(cut) : cutoff * cutoff;
  if (residuals) residuals->clear();
  for (const LevelPoint& p : levels_[static_cast<size_t>(level)]) {
    const Eigen::Vector3f pt = R * p.ray + t * p.idepth;  // = idepth * p_cur
    if (pt.z() <= 1e-6f) continue;
    const float iz = 1.0f / pt.z();
    const float u = fx * pt.x() * iz + cx, v = fy * pt.y() * iz + cy;
    ++tot;
    if (!insideLookup(u, v, L.width, L.height)) {
      energy += out_energy;
      continue;
    }
    const Eigen::Vector3f dI = interpolateDI(L.data(), u, v, L.width);
    const float r = dI[0] - (ea * p.ref_i + fb);
    if (residuals) residuals->push_back(r);
    const float ar = std::abs(r);
    if (ar > cutoff) {
      energy += out_energy;
      continue;
    }
    ++inl;
    ssq += r * r;
    float w;
    if (rob.tdist) {
      if (ar > rob.threshold) {
        energy += out_energy;
        continue;
      }
      w = static_cast<float>(rob.t.weight(r));
      energy += rob.t.energy(r);
    } else {
      w = ar < huber ? 1.0f : huber / ar;
      energy += ar < huber ? r * r : huber * (2 * ar - huber);
    }
    if (!H) continue;
    // p_cur = pt / idepth; z_cur = pt.z / idepth. Left perturbation: d p_cur = [I, -[p_cur]x] delta.
    const float X = pt.x() * iz, Y = pt.y() * iz;  // normalised coordinates
    const float id_z = p.idepth * iz;             // 1 / z_cur
    const float gx = dI[1] * fx, gy = dI[2] * fy;
    Eigen::Matrix<float, 8, 1> J;
    J[0] = gx * id_z;
    J[1] = gy * id_z;
    J[2] = -(gx * X + gy * Y) * id_z;
    J[3] = -gx * X * Y - gy * (1 + Y * Y);
    J[4] = gx * (1 + X * X) + gy * X * Y;
    J[5] = -gx * Y + gy * X;
    J[6] = -ea * p.ref_i;
    J[7] = -1.0f;
    Hf.noalias() += (w * J) * J.transpose();
    gf.noalias() += (w * r) * J;
    if (++cnt == 256) {
      *H += Hf.cast<double>();
      *g += gf.cast<double>();
      Hf.setZero();
      gf.setZero();
      cnt = 0;
    }
  }
  if (H) {
    *H += Hf.cast<double>();
    *g += gf.cast<double>();
  }
  if (n_in) *n_in = inl;
  if (n_total) *n_total = tot;
  if (sum_sq_in) *sum_sq_in = ssq;
  return energy;
}

std::vector<Eigen::Vector3f> Tracker::pointsInView(const SE3& T_cur_ref) const {
  std::vector<Eigen::Vector3f> out;
  if (levels_.empty()) return out;
  const PinholeCamera& c = cams_[0];
  const Eigen::Matrix3f R = T_cur_ref.rotation().cast<float>();
  const Eigen::Vector3f t = T_cur_ref.translation().cast<float>();
  out.reserve(levels_[0].size());
  for (const LevelPoint& p : levels_[0]) {
    if (p.idepth <= 0) continue;
    const Eigen::Vector3f X = R * (p.ray / p.idepth) + t;
    if (X.z() <= 1e-6f) continue;
    if (c.inImage(c.project(X.cast<double>()), 0)) out.push_back(X);
  }
  return out;
}

double Tracker::coarseCost(const ImagePyramid& cur, const SE3& T_cur_ref, double a, double b) const {
  const int level = static_cast<int>(levels_.size()) - 1;
  int n_in = 0, n_tot = 0;
  double ssq = 0;
  Robust huber;
  huber.huber = options_.huber_px;
  evaluate(cur, level, T_cur_ref, a, b, huber, options_.cutoff, nullptr, nullptr, &n_in, &n_tot, &ssq);
  if (n_tot == 0) return 1e9;
  // Penalise lost points with the cutoff so that hypotheses that see less are not preferred.
  return std::sqrt((ssq + (n_tot - n_in) * options_.cutoff * options_.cutoff) / n_tot);
}

TrackResult Tracker::track(const ImagePyramid& cur, const SE3& T_cur_ref_init, double a_init, double b_init) const {
  TrackResult res;
  res.T_cur_ref = T_cur_ref_init;
  res.a = a_init;
  res.b = b_init;
  res.rmse = 1e9;  // no fit (too few reference points): the RMSE says so too
  if (!ref_ || levels_.empty() || levels_[0].size() < 20) return res;
  SE3 T = T_cur_ref_init;
  double a = a_init, b = b_init;
  Robust rob;
  rob.huber = options_.huber_px;
  rob.tdist = options_.robust == "tdist";
  std::vector<float> fit_residuals;
  for (int level = static_cast<int>(levels_.size()) - 1; level >= 0; --level) {
    // Coarse levels tolerate larger residuals (blur, bigger motion in pixels of the finer levels).
    const double cutoff = options_.cutoff * (level > 0 ? 1.5 : 1.0);
    if (rob.tdist) {
      // DSM: the t is fitted to the level's residuals at its start and held during the level
      // (it defines the objective). All residuals in the image enter the fit; the outlier part
      // of the mixture (uniform over the grey-level range) takes the gross ones.
      evaluate(cur, level, T, a, b, rob, cutoff, nullptr, nullptr, nullptr, nullptr, nullptr, &fit_residuals);
      evenSubsample(fit_residuals, 1000);
      StudentTFitOptions fo;
      fo.outlier_range = 255.0;
      fo.max_iterations = 20;
      fo.tolerance = 1e-2;
      const StudentTFit f = fitStudentT(fit_residuals, fo, rob.t);
      if (f.ok) rob.t = f.dist;
      rob.threshold = rob.t.quantile(options_.inlier_percentile);
      if (level == 0) {
        res.tdist_nu = rob.t.nu;
        res.tdist_sigma = rob.t.sigma;
      }
    }
    double lambda = 1e-3;
    Eigen::Matrix<double, 8, 8> H;
    Eigen::Matrix<double, 8, 1> g;
    int n_in = 0, n_tot = 0;
    double ssq = 0;
    double E = evaluate(cur, level, T, a, b, rob, cutoff, &H, &g, &n_in, &n_tot, &ssq);
    for (int it = 0; it < options_.max_iterations; ++it) {
      Eigen::Matrix<double, 8, 8> Hl = H;
      for (int k = 0; k < 8; ++k) Hl(k, k) *= (1.0 + lambda);
      if (options_.affine_prior > 0) {
        Hl(6, 6) += options_.affine_prior * n_tot;
        Hl(7, 7) += options_.affine_prior * n_tot * 1e-4;
      }
      Eigen::Matrix<double, 8, 1> gl = g;
      if (options_.affine_prior > 0) {
        gl[6] += options_.affine_prior * n_tot * a;
        gl[7] += options_.affine_prior * n_tot * 1e-4 * b;
      }
      const Eigen::Matrix<double, 8, 1> delta = -Hl.ldlt().solve(gl);
      if (!delta.allFinite()) break;
      const SE3 T_new = SE3::exp(delta.head<6>()) * T;
      const double a_new = a + delta[6], b_new = b + delta[7];
      Eigen::Matrix<double, 8, 8> H_new;
      Eigen::Matrix<double, 8, 1> g_new;
      int ni = 0, nt = 0;
      double sq = 0;
      const double E_new = evaluate(cur, level, T_new, a_new, b_new, rob, cutoff, &H_new, &g_new, &ni, &nt, &sq);
      if (E_new < E) {
        T = T_new; a = a_new; b = b_new;
        H = H_new; g = g_new; E = E_new;
        n_in = ni; n_tot = nt; ssq = sq;
        lambda = std::max(lambda * 0.5, 1e-6);
        if (delta.head<6>().norm() < 1e-5 && std::abs(delta[6]) < 1e-5) break;
      } else {
        lambda *= 4.0;
        if (lambda > 1e4) break;
      }
    }
    if (level == 0) {
      res.rmse = n_in > 0 ? std::sqrt(ssq / n_in) : 1e9;
      res.inlier_ratio = n_tot > 0 ? static_cast<double>(n_in) / n_tot : 0.0;
      res.points = n_tot;
      res.inliers = n_in;
    }
  }
  res.T_cur_ref = T;
  res.a = a;
  res.b = b;
  // A brightness change beyond max_affine_a (log gain) is not believed: a flat or blank image
  // can be 'matched' by driving the gain to zero.
  res.ok = res.rmse < options_.lost_rmse && res.inlier_ratio >= options_.min_inlier_ratio && T.isFinite() &&
           std::abs(a) < options_.max_affine_a;
  // Optical flow measures for the keyframe decision (level 0).
  const PinholeCamera& c = cams_[0];
  const Eigen::Matrix3d R = T.rotation();
  const Vec3 t = T.translation();
  double sum_t = 0, sum_rt = 0;
  int n = 0, n_visible = 0;
  for (const LevelPoint& p : levels_[0]) {
    const Vec3 ray = p.ray.cast<double>();
    const Vec3 pt_t = ray + t * p.idepth;
    const Vec3 pt_rt = R * ray + t * p.idepth;
    if (pt_rt.z() > 1e-6) {
      const Vec2 uv = c.project(pt_rt);
      if (insideLookup(uv.x(), uv.y(), c.width, c.height)) ++n_visible;
    }
    if (pt_t.z() <= 1e-6 || pt_rt.z() <= 1e-6) continue;
    const Vec2 ut = c.project(pt_t), urt = c.project(pt_rt);
    // As DSO: only points that stay in the image count (a point that leaves it, or one close to
    // the camera plane, would dominate the RMS with an arbitrarily large shift).
    if (!c.inImage(ut, 2) || !c.inImage(urt, 2)) continue;
    sum_t += (ut - Vec2(p.u, p.v)).squaredNorm();
    sum_rt += (urt - Vec2(p.u, p.v)).squaredNorm();
    ++n;
  }
  res.visible = n_visible;
  if (!levels_[0].empty()) res.visible_ratio = static_cast<double>(n_visible) / static_cast<double>(levels_[0].size());
  if (n > 0) {
    res.flow_t = std::sqrt(sum_t / n);
    res.flow_rt = std::sqrt(sum_rt / n);
  }
  return res;
}

int keepMostExplaining(const Tracker& tracker, const ImagePyramid& cur, const std::vector<SE3>& starts, double a, double b,
                       double margin, TrackResult& best) {
  int winner = -1;
  for (size_t i = 0; i < starts.size(); ++i) {
    const TrackResult r = tracker.track(cur, starts[i], a, b);
    if (r.ok && explainedShare(r) >= explainedShare(best) + margin) {
      best = r;
      winner = static_cast<int>(i);
    }
  }
  return winner;
}

}  // namespace dsmloop

