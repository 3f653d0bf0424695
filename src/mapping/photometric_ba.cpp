#include "dsmloop/mapping/photometric_ba.h"

#include <oneapi/tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

namespace dsmloop {

namespace {
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;
using Mat84 = Eigen::Matrix<double, 8, 4>;
using Mat4d = Eigen::Matrix<double, 4, 4>;
using Vec4d = Eigen::Matrix<double, 4, 1>;

struct FrameState {
  SE3 T_cw;  // camera from world
  double a, b;
};

// Per pattern pixel k the Jacobian of the residual with respect to a frame's 8 parameters is
// M_frame * z_k with z_k = (gx, gy, A_k, 1): the geometric part is the image gradient through
// the 2x6 projection Jacobian, shared by the whole pattern (DSO's approximation). So one
// observation accumulates only Z = sum w z z^T (4x4) and zr = sum w z r, and the 8x8 blocks
// follow as M Z M^T.
struct ObsLin {
  double energy = 0, sum_sq = 0;
  int n = 0;
  Mat84 Mh, Mt;
  Vec4d md;  // depth: J_d,k = md^T z_k
  Mat4d Z;
  Vec4d zr;
};

struct PairPose {
  Mat3 R;  // R_target_host
  Vec3 t;
};

bool evalObs(const MapPoint& p, const Keyframe& host, const Keyframe& target, const FrameState& fh,
             const FrameState& ft, const PairPose& pp, const PinholeCamera& cam, const BundleAdjustmentOptions& o, bool lin,
             ObsLin* out) {
  const Mat3& R = pp.R;
  const Vec3& t = pp.t;
  const Vec3 ray = cam.unproject(Vec2(p.u, p.v));
  const double rho = p.idepth;
  const Vec3 pt = R * ray + t * rho;  // = rho * p_t
  if (pt.z() <= 1e-6) return false;
  const double iz = 1.0 / pt.z();
  const double u = cam.fx * pt.x() * iz + cam.cx, v = cam.fy * pt.y() * iz + cam.cy;
  const PyramidLevel& L = target.pyramid.level(0);
  if (!(u > 3 && v > 3 && u < L.width - 4 && v < L.height - 4)) return false;
  const double alpha = std::exp(ft.a - fh.a) * target.exposure / host.exposure;
  const double c2 = o.gradient_weight_c * o.gradient_weight_c;
  const float fu = static_cast<float>(u), fv = static_cast<float>(v);
  out->energy = 0;
  out->sum_sq = 0;
  out->n = 0;
  if (lin) {
    out->Z.setZero();
    out->zr.setZero();
  }
  for (int k = 0; k < kPatternSize; ++k) {
    const Eigen::Vector3f d = interpolateDI(L.data(), fu + kPattern[k][0], fv + kPattern[k][1], L.width);
    const double Ih = p.intensity[static_cast<size_t>(k)];
    const double r = d[0] - ft.b - alpha * (Ih - fh.b);
    const double g2 = static_cast<double>(d[1]) * d[1] + static_cast<double>(d[2]) * d[2];
    const double wg = c2 / (c2 + g2);
    const double ar = std::abs(r);
    const double wh = ar < o.huber_px ? 1.0 : o.huber_px / ar;
    out->energy += wg * (ar < o.huber_px ? r * r : o.huber_px * (2 * ar - o.huber_px));
    out->sum_sq += r * r;
    ++out->n;
    if (!lin) continue;
    const double w = wg * wh;
    const Vec4d z(d[1], d[2], -alpha * (Ih - fh.b), 1.0);
    out->Z.noalias() += (w * z) * z.transpose();
    out->zr.noalias() += (w * r) * z;
  }
  if (!lin) return true;
  const double X = pt.x() * iz, Y = pt.y() * iz;
  const double idz = rho * iz;  // 1 / z_t
  Eigen::Matrix<double, 2, 3> Jproj;
  Jproj << cam.fx * idz, 0, -cam.fx * X * idz, 0, cam.fy * idz, -cam.fy * Y * idz;
  const Vec3 p_t = pt / rho;
  const Vec3 p_h = ray / rho;
  Eigen::Matrix<double, 3, 6> dpt_dt, tmp;
  dpt_dt.leftCols<3>().setIdentity();
  dpt_dt.rightCols<3>() = -hat(p_t);
  tmp.leftCols<3>().setIdentity();
  tmp.rightCols<3>() = -hat(p_h);
  const Eigen::Matrix<double, 3, 6> dpt_dh = -R * tmp;
  const Vec3 dpt_drho = -R * ray / (rho * rho);
  out->Mt.setZero();
  out->Mh.setZero();
  out->Mt.topLeftCorner<6, 2>() = (Jproj * dpt_dt).transpose();
  out->Mh.topLeftCorner<6, 2>() = (Jproj * dpt_dh).transpose();
  // Target: r = I_t - b_t - alpha (I_h - b_h); d r / d a_t = -alpha (I_h - b_h) = z[2]; d r / d b_t = -1.
  out->Mt(6, 2) = 1.0;
  out->Mt(7, 3) = -1.0;
  // Host: d r / d a_h = +alpha (I_h - b_h) = -z[2]; d r / d b_h = alpha.
  out->Mh(6, 2) = -1.0;
  out->Mh(7, 3) = alpha;
  out->md.setZero();
  out->md.head<2>() = Jproj * dpt_drho;
  return true;
}

struct PRef {
  int host;
  MapPoint* p;
};

// Linearisation of one point: its contributions to the frame system and its depth terms.
struct PointLin {
  double Hdd = 0, bd = 0;
  std::vector<std::pair<int, Vec8>> Hfd;  // (variable frame, d^2E / d frame d depth)
};

constexpr size_t kChunk = 256;  // fixed chunks: the sums do not depend on thread scheduling
}  // namespace

ObservationJacobian observationJacobian(const MapPoint& p, const Keyframe& host, const Keyframe& target,
                                        const PinholeCamera& cam, const BundleAdjustmentOptions& o) {
  // The same state, pair pose and evalObs as bundleAdjust; the per-pixel rows are expanded from
  // evalObs's reduced form J_k = M * z_k with z_k as evalObs builds it.
  ObservationJacobian out;
  const FrameState fh{host.T_world_cam.inverse(), host.light.a, host.light.b};
  const FrameState ft{target.T_world_cam.inverse(), target.light.a, target.light.b};
  const SE3 T_th = ft.T_cw * fh.T_cw.inverse();
  const PairPose pp{T_th.rotation(), T_th.translation()};
  ObsLin ol;
  if (!evalObs(p, host, target, fh, ft, pp, cam, o, true, &ol)) return out;
  out.valid = true;
  out.energy = ol.energy;
  out.sum_sq = ol.sum_sq;
  const Vec3 pt = pp.R * cam.unproject(Vec2(p.u, p.v)) + pp.t * static_cast<double>(p.idepth);
  const double u = cam.fx * pt.x() / pt.z() + cam.cx, v = cam.fy * pt.y() / pt.z() + cam.cy;
  const PyramidLevel& L = target.pyramid.level(0);
  const double alpha = std::exp(ft.a - fh.a) * target.exposure / host.exposure;
  for (int k = 0; k < kPatternSize; ++k) {
    const Eigen::Vector3f d = interpolateDI(L.data(), static_cast<float>(u) + kPattern[k][0], static_cast<float>(v) + kPattern[k][1], L.width);
    const double Ih = p.intensity[static_cast<size_t>(k)];
    out.residuals[k] = d[0] - ft.b - alpha * (Ih - fh.b);
    const Vec4d z(d[1], d[2], -alpha * (Ih - fh.b), 1.0);
    out.J_host.row(k) = (ol.Mh * z).transpose();
    out.J_target.row(k) = (ol.Mt * z).transpose();
    out.J_idepth[k] = ol.md.dot(z);
  }
  return out;
}

BundleAdjustmentReport bundleAdjust(const std::vector<Keyframe*>& window, const PinholeCamera& cam,
                                    const BundleAdjustmentOptions& o) {
  BundleAdjustmentReport rep;
  const int nf = static_cast<int>(window.size());
  if (nf < 2) return rep;
  auto W = [&](int i) -> Keyframe& { return *window[static_cast<size_t>(i)]; };
  std::vector<FrameState> st(static_cast<size_t>(nf));
  for (int i = 0; i < nf; ++i) st[static_cast<size_t>(i)] = {W(i).T_world_cam.inverse(), W(i).light.a, W(i).light.b};
  std::vector<int> var(static_cast<size_t>(nf), -1);
  int nv = 0;
  for (int i = 0; i < nf; ++i)
    if (!W(i).fixed) var[static_cast<size_t>(i)] = nv++;
  if (nv == 0) return rep;

  // Relative poses target <- host for every pair, recomputed when the states change.
  auto pairTable = [nf](const std::vector<FrameState>& S) {
    std::vector<PairPose> tab(static_cast<size_t>(nf * nf));
    for (int h = 0; h < nf; ++h)
      for (int t = 0; t < nf; ++t) {
        const SE3 T_th = S[static_cast<size_t>(t)].T_cw * S[static_cast<size_t>(h)].T_cw.inverse();
        tab[static_cast<size_t>(t * nf + h)] = {T_th.rotation(), T_th.translation()};
      }
    return tab;
  };
  std::vector<PairPose> pair_cur = pairTable(st);
  auto PP = [&](const std::vector<FrameState>&, int h, int t) -> const PairPose& { return pair_cur[static_cast<size_t>(t * nf + h)]; };

  std::vector<PRef> pts;
  for (int h = 0; h < nf; ++h)
    for (MapPoint& p : W(h).points)
      if (!p.outlier) pts.push_back({h, &p});
  rep.points = static_cast<int>(pts.size());
  const size_t np = pts.size();
  const size_t nchunks = (np + kChunk - 1) / kChunk;
  // Observation mask per point and target (outliers dropped once, at the start).
  std::vector<std::vector<char>> active(np, std::vector<char>(static_cast<size_t>(nf), 0));
  tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
    ObsLin ol;
    for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
      int good = 0;
      for (int t = 0; t < nf; ++t) {
        if (t == pts[i].host) continue;
        if (evalObs(*pts[i].p, W(pts[i].host), W(t), st[static_cast<size_t>(pts[i].host)], st[static_cast<size_t>(t)], PP(st, pts[i].host, t), cam, o, false, &ol) &&
            std::sqrt(ol.sum_sq / ol.n) <= o.outlier_rms) {
          active[i][static_cast<size_t>(t)] = 1;
          ++good;
        }
      }
      pts[i].p->observations = good;
    }
  });

  auto totalEnergy = [&](const std::vector<FrameState>& S, const std::vector<float>* idepths, double* rms, int* nres) {
    const std::vector<PairPose> pair_s = pairTable(S);
    auto PPS = [&](int h, int t) -> const PairPose& { return pair_s[static_cast<size_t>(t * nf + h)]; };
    std::vector<double> E(nchunks, 0.0), SQ(nchunks, 0.0);
    std::vector<int> N(nchunks, 0);
    tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
      ObsLin ol;
      for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
        MapPoint p = *pts[i].p;
        if (idepths) p.idepth = (*idepths)[i];
        for (int t = 0; t < nf; ++t) {
          if (!active[i][static_cast<size_t>(t)]) continue;
          if (!evalObs(p, W(pts[i].host), W(t), S[static_cast<size_t>(pts[i].host)], S[static_cast<size_t>(t)], PPS(pts[i].host, t), cam, o, false, &ol)) {
            E[c] += o.outlier_rms * o.outlier_rms * kPatternSize;  // left the image: a constant penalty
            continue;
          }
          E[c] += ol.energy;
          SQ[c] += ol.sum_sq;
          N[c] += ol.n;
        }
      }
    });
    double e = 0, sq = 0;
    int n = 0;
    for (size_t c = 0; c < nchunks; ++c) { e += E[c]; sq += SQ[c]; n += N[c]; }
    if (rms) *rms = n ? std::sqrt(sq / n) : 0.0;
    if (nres) *nres = n;
    for (int f = 0; f < nf; ++f)
      e += o.affine_prior_a * S[static_cast<size_t>(f)].a * S[static_cast<size_t>(f)].a + o.affine_prior_b * S[static_cast<size_t>(f)].b * S[static_cast<size_t>(f)].b;
    return e;
  };

  double rms0 = 0;
  double E = totalEnergy(st, nullptr, &rms0, &rep.residuals);
  rep.initial_rms = rms0;
  rep.final_rms = rms0;
  double lambda = 1e-4;
  const int N = 8 * nv;
  std::vector<PointLin> plin(np);
  for (int it = 0; it < o.iterations; ++it) {
    // Linearise: per chunk a frame system, then summed in chunk order.
    std::vector<Eigen::MatrixXd> Hc(nchunks, Eigen::MatrixXd::Zero(N, N));
    std::vector<Eigen::VectorXd> gc(nchunks, Eigen::VectorXd::Zero(N));
    tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
      ObsLin ol;
      Eigen::MatrixXd& H = Hc[c];
      Eigen::VectorXd& g = gc[c];
      for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
        const int h = pts[i].host;
        const int vh = var[static_cast<size_t>(h)];
        PointLin& pl = plin[i];
        pl.Hdd = 0;
        pl.bd = 0;
        pl.Hfd.clear();
        Vec8 Jhd_sum = Vec8::Zero();
        for (int t = 0; t < nf; ++t) {
          if (!active[i][static_cast<size_t>(t)]) continue;
          if (!evalObs(*pts[i].p, W(h), W(t), st[static_cast<size_t>(h)], st[static_cast<size_t>(t)], PP(st, h, t), cam, o, true, &ol)) continue;
          const int vt = var[static_cast<size_t>(t)];
          const Eigen::Matrix<double, 4, 8> ZMt_ = ol.Z * ol.Mt.transpose();
          const Vec4d Zmd = ol.Z * ol.md;
          if (vh >= 0) {
            H.block<8, 8>(8 * vh, 8 * vh).noalias() += ol.Mh * ol.Z * ol.Mh.transpose();
            g.segment<8>(8 * vh).noalias() += ol.Mh * ol.zr;
          }
          if (vt >= 0) {
            H.block<8, 8>(8 * vt, 8 * vt).noalias() += ol.Mt * ZMt_;
            g.segment<8>(8 * vt).noalias() += ol.Mt * ol.zr;
            pl.Hfd.push_back({vt, ol.Mt * Zmd});
          }
          if (vh >= 0 && vt >= 0) {
            const Mat8 Hht = ol.Mh * ZMt_;
            H.block<8, 8>(8 * vh, 8 * vt) += Hht;
            H.block<8, 8>(8 * vt, 8 * vh) += Hht.transpose();
          }
          Jhd_sum.noalias() += ol.Mh * Zmd;
          pl.Hdd += ol.md.dot(Zmd);
          pl.bd += ol.md.dot(ol.zr);
        }
        if (vh >= 0) pl.Hfd.push_back({vh, Jhd_sum});
      }
    });
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(N, N);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(N);
    for (size_t c = 0; c < nchunks; ++c) { H += Hc[c]; g += gc[c]; }
    for (int f = 0; f < nf; ++f) {
      const int vf = var[static_cast<size_t>(f)];
      if (vf < 0) continue;
      H(8 * vf + 6, 8 * vf + 6) += o.affine_prior_a;
      H(8 * vf + 7, 8 * vf + 7) += o.affine_prior_b;
      g[8 * vf + 6] += o.affine_prior_a * st[static_cast<size_t>(f)].a;
      g[8 * vf + 7] += o.affine_prior_b * st[static_cast<size_t>(f)].b;
    }
    bool accepted = false;
    for (int attempt = 0; attempt < 5 && !accepted; ++attempt) {
      // Schur complement of the depths (per chunk, summed in order).
      std::vector<Eigen::MatrixXd> Sc(nchunks, Eigen::MatrixXd::Zero(N, N));
      std::vector<Eigen::VectorXd> sc(nchunks, Eigen::VectorXd::Zero(N));
      tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
        for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
          const PointLin& pl = plin[i];
          if (pl.Hdd < 1e-10) continue;
          const double hd = pl.Hdd * (1.0 + lambda);
          for (const auto& [fa, va] : pl.Hfd) {
            sc[c].segment<8>(8 * fa).noalias() += va * (pl.bd / hd);
            for (const auto& [fb, vb] : pl.Hfd) Sc[c].block<8, 8>(8 * fa, 8 * fb).noalias() += va * (vb.transpose() / hd);
          }
        }
      });
      Eigen::MatrixXd Hs = H;
      Eigen::VectorXd gs = g;
      for (size_t c = 0; c < nchunks; ++c) { Hs -= Sc[c]; gs -= sc[c]; }
      for (int k = 0; k < N; ++k) Hs(k, k) += lambda * H(k, k) + 1e-9;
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
      std::vector<float> idn(np);
      for (size_t i = 0; i < np; ++i) {
        const PointLin& pl = plin[i];
        double nid = pts[i].p->idepth;
        if (pl.Hdd >= 1e-10) {
          double s = pl.bd;
          for (const auto& [fa, va] : pl.Hfd) s += va.dot(dx.segment<8>(8 * fa));
          nid += -s / (pl.Hdd * (1.0 + lambda));
        }
        if (!(nid > 1e-4)) nid = std::max(1e-4, 0.5 * static_cast<double>(pts[i].p->idepth));
        idn[i] = static_cast<float>(nid);
      }
      double rms = 0;
      const double E_new = totalEnergy(st_new, &idn, &rms, nullptr);
      if (E_new < E) {
        accepted = true;
        const double rel = (E - E_new) / std::max(E, 1e-12);
        E = E_new;
        st = st_new;
        pair_cur = pairTable(st);
        for (size_t i = 0; i < np; ++i) pts[i].p->idepth = idn[i];
        rep.final_rms = rms;
        lambda = std::max(lambda * 0.5, 1e-7);
        if (rel < 1e-4) it = o.iterations;  // converged
      } else {
        lambda *= 4;
      }
    }
    rep.iterations = std::min(it + 1, o.iterations);
    if (!accepted) break;
  }
  for (int f = 0; f < nf; ++f) {
    if (var[static_cast<size_t>(f)] < 0) continue;
    Keyframe& k = W(f);
    k.T_world_cam = st[static_cast<size_t>(f)].T_cw.inverse();
    k.light.a = st[static_cast<size_t>(f)].a;
    k.light.b = st[static_cast<size_t>(f)].b;
  }
  // Outlier points: fewer than half of the keyframes that see them agree after optimisation.
  std::vector<int> removed(nchunks, 0);
  tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
    ObsLin ol;
    for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
      int good = 0, seen = 0;
      for (int t = 0; t < nf; ++t) {
        if (t == pts[i].host) continue;
        if (!evalObs(*pts[i].p, W(pts[i].host), W(t), st[static_cast<size_t>(pts[i].host)], st[static_cast<size_t>(t)], PP(st, pts[i].host, t), cam, o, false, &ol)) continue;
        ++seen;
        if (std::sqrt(ol.sum_sq / ol.n) <= o.outlier_rms) ++good;
      }
      pts[i].p->observations = good;
      if (seen > 0 && good * 2 < seen) {
        pts[i].p->outlier = true;
        ++removed[c];
      }
    }
  });
  for (int r : removed) rep.outliers_removed += r;
  return rep;
}

}  // namespace dsmloop
