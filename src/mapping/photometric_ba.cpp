#include "dsmloop/mapping/photometric_ba.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace dsmloop {

namespace {
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;

struct FrameState {
  SE3 T_cw;  // camera from world
  double a, b;
};

struct Obs {
  int target;
  Vec8 J_h, J_t;  // summed over the pattern: not stored; only per-residual use
};

// Evaluates one observation (point hosted in frame h seen in frame t). Returns false when the
// point does not project into t. Accumulates energy and, if lin, the Jacobian products.
struct ObsLin {
  double energy = 0, sum_sq = 0;
  int n = 0;
  Mat8 Hhh, Hht, Htt;
  Vec8 bh, bt;
  Vec8 Jhd, Jtd;  // sum w * J_frame * J_depth
  double Hdd = 0, bd = 0;
};

bool evalObs(const MapPoint& p, const Keyframe& host, const Keyframe& target, const FrameState& fh,
             const FrameState& ft, const PinholeCamera& cam, const BundleAdjustmentOptions& o, bool lin, ObsLin* out) {
  const SE3 T_th = ft.T_cw * fh.T_cw.inverse();
  const Mat3 R = T_th.rotation();
  const Vec3 t = T_th.translation();
  const Vec3 ray = cam.unproject(Vec2(p.u, p.v));
  const double rho = p.idepth;
  const Vec3 pt = R * ray + t * rho;  // = rho * p_t
  if (pt.z() <= 1e-6) return false;
  const double iz = 1.0 / pt.z();
  const double u = cam.fx * pt.x() * iz + cam.cx, v = cam.fy * pt.y() * iz + cam.cy;
  const PyramidLevel& L = target.pyramid.level(0);
  if (!(u > 3 && v > 3 && u < L.width - 4 && v < L.height - 4)) return false;
  const double X = pt.x() * iz, Y = pt.y() * iz;
  const double idz = rho * iz;  // 1 / z_t
  // d(u,v)/d p_t
  Eigen::Matrix<double, 2, 3> Jproj;
  Jproj << cam.fx * idz, 0, -cam.fx * X * idz, 0, cam.fy * idz, -cam.fy * Y * idz;
  const Vec3 p_t = pt / rho;
  const Vec3 p_h = ray / rho;
  Eigen::Matrix<double, 3, 6> dpt_dt, dpt_dh;
  dpt_dt.leftCols<3>().setIdentity();
  dpt_dt.rightCols<3>() = -hat(p_t);
  Eigen::Matrix<double, 3, 6> tmp;
  tmp.leftCols<3>().setIdentity();
  tmp.rightCols<3>() = -hat(p_h);
  dpt_dh = -R * tmp;
  const Vec3 dpt_drho = -R * ray / (rho * rho);
  const Eigen::Matrix<double, 2, 6> Juv_t = Jproj * dpt_dt;
  const Eigen::Matrix<double, 2, 6> Juv_h = Jproj * dpt_dh;
  const Eigen::Vector2d Juv_d = Jproj * dpt_drho;

  const double alpha = std::exp(ft.a - fh.a) * target.exposure / host.exposure;
  const double c2 = o.gradient_weight_c * o.gradient_weight_c;
  if (lin) {
    out->Hhh.setZero(); out->Hht.setZero(); out->Htt.setZero();
    out->bh.setZero(); out->bt.setZero(); out->Jhd.setZero(); out->Jtd.setZero();
    out->Hdd = 0; out->bd = 0;
  }
  out->energy = 0;
  out->sum_sq = 0;
  out->n = 0;
  for (int k = 0; k < kPatternSize; ++k) {
    const float pu = static_cast<float>(u) + kPattern[k][0], pv = static_cast<float>(v) + kPattern[k][1];
    const Eigen::Vector3f d = interpolateDI(L.data(), pu, pv, L.width);
    const double Ih = p.intensity[static_cast<size_t>(k)];
    const double r = d[0] - ft.b - alpha * (Ih - fh.b);
    const double g2 = static_cast<double>(d[1]) * d[1] + static_cast<double>(d[2]) * d[2];
    const double wg = c2 / (c2 + g2);
    const double ar = std::abs(r);
    const double wh = ar < o.huber_px ? 1.0 : o.huber_px / ar;
    const double w = wg * wh;
    out->energy += wg * (ar < o.huber_px ? r * r : o.huber_px * (2 * ar - o.huber_px));
    out->sum_sq += r * r;
    ++out->n;
    if (!lin) continue;
    const Eigen::RowVector2d grad(d[1], d[2]);
    Vec8 Jt, Jh;
    Jt.head<6>() = (grad * Juv_t).transpose();
    Jh.head<6>() = (grad * Juv_h).transpose();
    Jt[6] = -alpha * (Ih - fh.b);
    Jt[7] = -1.0;
    Jh[6] = alpha * (Ih - fh.b);
    Jh[7] = alpha;
    const double Jd = grad * Juv_d;
    out->Hhh.noalias() += w * Jh * Jh.transpose();
    out->Hht.noalias() += w * Jh * Jt.transpose();
    out->Htt.noalias() += w * Jt * Jt.transpose();
    out->bh += w * r * Jh;
    out->bt += w * r * Jt;
    out->Jhd += w * Jd * Jh;
    out->Jtd += w * Jd * Jt;
    out->Hdd += w * Jd * Jd;
    out->bd += w * Jd * r;
  }
  return true;
}
}  // namespace

BundleAdjustmentReport bundleAdjust(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                    const BundleAdjustmentOptions& o) {
  BundleAdjustmentReport rep;
  const int nf = static_cast<int>(window.size());
  if (nf < 2) return rep;
  std::vector<FrameState> st(static_cast<size_t>(nf));
  for (int i = 0; i < nf; ++i) st[static_cast<size_t>(i)] = {window[static_cast<size_t>(i)]->T_world_cam.inverse(), window[static_cast<size_t>(i)]->light.a, window[static_cast<size_t>(i)]->light.b};
  // Variable index of each frame (-1: fixed).
  std::vector<int> var(static_cast<size_t>(nf), -1);
  int nv = 0;
  for (int i = 0; i < nf; ++i)
    if (!window[static_cast<size_t>(i)]->fixed) var[static_cast<size_t>(i)] = nv++;
  if (nv == 0) return rep;

  struct PRef { int host; MapPoint* p; };
  std::vector<PRef> pts;
  for (int h = 0; h < nf; ++h)
    for (MapPoint& p : window[static_cast<size_t>(h)]->points)
      if (!p.outlier) pts.push_back({h, &p});
  rep.points = static_cast<int>(pts.size());
  // Observation mask per point and target: decided at the first linearisation, outliers dropped.
  std::vector<std::vector<char>> active(pts.size(), std::vector<char>(static_cast<size_t>(nf), 1));

  auto totalEnergy = [&](const std::vector<FrameState>& S, const std::vector<float>* idepths, double* rms, int* nres) {
    double E = 0, sq = 0;
    int n = 0;
    ObsLin ol;
    for (size_t i = 0; i < pts.size(); ++i) {
      MapPoint p = *pts[i].p;
      if (idepths) p.idepth = (*idepths)[i];
      for (int t = 0; t < nf; ++t) {
        if (t == pts[i].host || !active[i][static_cast<size_t>(t)]) continue;
        if (!evalObs(p, *window[static_cast<size_t>(pts[i].host)], *window[static_cast<size_t>(t)], S[static_cast<size_t>(pts[i].host)], S[static_cast<size_t>(t)], cam, o, false, &ol)) continue;
        E += ol.energy;
        sq += ol.sum_sq;
        n += ol.n;
      }
    }
    if (rms) *rms = n ? std::sqrt(sq / n) : 0.0;
    if (nres) *nres = n;
    // Affine priors.
    for (int f = 0; f < nf; ++f) {
      E += o.affine_prior_a * S[static_cast<size_t>(f)].a * S[static_cast<size_t>(f)].a + o.affine_prior_b * S[static_cast<size_t>(f)].b * S[static_cast<size_t>(f)].b;
    }
    return E;
  };

  // Remove outlier observations once, at the start.
  {
    ObsLin ol;
    for (size_t i = 0; i < pts.size(); ++i) {
      int good = 0;
      for (int t = 0; t < nf; ++t) {
        if (t == pts[i].host) continue;
        if (!evalObs(*pts[i].p, *window[static_cast<size_t>(pts[i].host)], *window[static_cast<size_t>(t)], st[static_cast<size_t>(pts[i].host)], st[static_cast<size_t>(t)], cam, o, false, &ol) ||
            std::sqrt(ol.sum_sq / ol.n) > o.outlier_rms) {
          active[i][static_cast<size_t>(t)] = 0;
        } else {
          ++good;
        }
      }
      pts[i].p->observations = good;
    }
  }

  double rms0 = 0;
  double E = totalEnergy(st, nullptr, &rms0, &rep.residuals);
  rep.initial_rms = rms0;
  double lambda = 1e-4;
  const int N = 8 * nv;
  for (int it = 0; it < o.iterations; ++it) {
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(N, N);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(N);
    std::vector<double> Hdd(pts.size(), 0.0), bd(pts.size(), 0.0);
    // Per point: its frame-depth coupling vectors (per window frame, 8 each).
    std::vector<std::vector<std::pair<int, Vec8>>> Hfd(pts.size());
    ObsLin ol;
    for (size_t i = 0; i < pts.size(); ++i) {
      const int h = pts[i].host;
      Vec8 Jhd_sum = Vec8::Zero();
      for (int t = 0; t < nf; ++t) {
        if (t == h || !active[i][static_cast<size_t>(t)]) continue;
        if (!evalObs(*pts[i].p, *window[static_cast<size_t>(h)], *window[static_cast<size_t>(t)], st[static_cast<size_t>(h)], st[static_cast<size_t>(t)], cam, o, true, &ol)) continue;
        const int vh = var[static_cast<size_t>(h)], vt = var[static_cast<size_t>(t)];
        if (vh >= 0) {
          H.block<8, 8>(8 * vh, 8 * vh) += ol.Hhh;
          g.segment<8>(8 * vh) += ol.bh;
        }
        if (vt >= 0) {
          H.block<8, 8>(8 * vt, 8 * vt) += ol.Htt;
          g.segment<8>(8 * vt) += ol.bt;
          Hfd[i].push_back({vt, ol.Jtd});
        }
        if (vh >= 0 && vt >= 0) {
          H.block<8, 8>(8 * vh, 8 * vt) += ol.Hht;
          H.block<8, 8>(8 * vt, 8 * vh) += ol.Hht.transpose();
        }
        Jhd_sum += ol.Jhd;
        Hdd[i] += ol.Hdd;
        bd[i] += ol.bd;
      }
      if (var[static_cast<size_t>(h)] >= 0) Hfd[i].push_back({var[static_cast<size_t>(h)], Jhd_sum});
    }
    // Affine priors on the variables.
    for (int f = 0; f < nf; ++f) {
      const int vf = var[static_cast<size_t>(f)];
      if (vf < 0) continue;
      H(8 * vf + 6, 8 * vf + 6) += o.affine_prior_a;
      H(8 * vf + 7, 8 * vf + 7) += o.affine_prior_b;
      g[8 * vf + 6] += o.affine_prior_a * st[static_cast<size_t>(f)].a;
      g[8 * vf + 7] += o.affine_prior_b * st[static_cast<size_t>(f)].b;
    }
    bool accepted = false;
    for (int attempt = 0; attempt < 4 && !accepted; ++attempt) {
      // Schur complement of the depths.
      Eigen::MatrixXd Hs = H;
      Eigen::VectorXd gs = g;
      for (int k = 0; k < N; ++k) Hs(k, k) *= (1.0 + lambda);
      std::vector<double> hdd_damped(pts.size());
      for (size_t i = 0; i < pts.size(); ++i) {
        const double hd = Hdd[i] * (1.0 + lambda) + 1e-8;
        hdd_damped[i] = hd;
        // Merge duplicate frames in Hfd[i] implicitly: the outer products sum correctly.
        for (const auto& [fa, va] : Hfd[i]) {
          gs.segment<8>(8 * fa) -= va * (bd[i] / hd);
          for (const auto& [fb, vb] : Hfd[i]) Hs.block<8, 8>(8 * fa, 8 * fb) -= va * vb.transpose() / hd;
        }
      }
      const Eigen::VectorXd dx = -Hs.ldlt().solve(gs);
      if (!dx.allFinite()) { lambda *= 10; continue; }
      std::vector<FrameState> st_new = st;
      for (int f = 0; f < nf; ++f) {
        const int vf = var[static_cast<size_t>(f)];
        if (vf < 0) continue;
        st_new[static_cast<size_t>(f)].T_cw = SE3::exp(dx.segment<6>(8 * vf)) * st[static_cast<size_t>(f)].T_cw;
        st_new[static_cast<size_t>(f)].a += dx[8 * vf + 6];
        st_new[static_cast<size_t>(f)].b += dx[8 * vf + 7];
      }
      std::vector<float> idn(pts.size());
      for (size_t i = 0; i < pts.size(); ++i) {
        double s = bd[i];
        for (const auto& [fa, va] : Hfd[i]) s += va.dot(dx.segment<8>(8 * fa));
        const double dd = Hdd[i] > 1e-10 ? -s / hdd_damped[i] : 0.0;
        double nid = pts[i].p->idepth + dd;
        if (!(nid > 1e-4)) nid = std::max(1e-4, 0.5 * static_cast<double>(pts[i].p->idepth));
        idn[i] = static_cast<float>(nid);
      }
      double rms = 0;
      const double E_new = totalEnergy(st_new, &idn, &rms, nullptr);
      if (E_new < E) {
        accepted = true;
        E = E_new;
        st = st_new;
        for (size_t i = 0; i < pts.size(); ++i) pts[i].p->idepth = idn[i];
        rep.final_rms = rms;
        lambda = std::max(lambda * 0.5, 1e-7);
      } else {
        lambda *= 8;
      }
    }
    rep.iterations = it + 1;
    if (!accepted) break;
  }
  if (rep.final_rms == 0) rep.final_rms = rep.initial_rms;
  for (int f = 0; f < nf; ++f) {
    if (var[static_cast<size_t>(f)] < 0) continue;
    Keyframe* k = window[static_cast<size_t>(f)];
    k->T_world_cam = st[static_cast<size_t>(f)].T_cw.inverse();
    k->light.a = st[static_cast<size_t>(f)].a;
    k->light.b = st[static_cast<size_t>(f)].b;
  }
  // Outlier points: no good observation in any other keyframe of the window after optimisation.
  ObsLin ol;
  for (size_t i = 0; i < pts.size(); ++i) {
    int good = 0, seen = 0;
    for (int t = 0; t < nf; ++t) {
      if (t == pts[i].host) continue;
      if (!evalObs(*pts[i].p, *window[static_cast<size_t>(pts[i].host)], *window[static_cast<size_t>(t)], st[static_cast<size_t>(pts[i].host)], st[static_cast<size_t>(t)], cam, o, false, &ol)) continue;
      ++seen;
      if (std::sqrt(ol.sum_sq / ol.n) <= o.outlier_rms) ++good;
    }
    pts[i].p->observations = good;
    if (seen > 0 && good * 2 < seen) {
      pts[i].p->outlier = true;
      ++rep.outliers_removed;
    }
  }
  return rep;
}

}  // namespace dsmloop
