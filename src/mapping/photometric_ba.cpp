#include "dsmloop/mapping/photometric_ba.h"

#include <oneapi/tbb/parallel_for.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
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

// The gradient-dependent weight of a residual, c^2 / (c^2 + |grad|^2), from an interpolated
// (intensity, gx, gy) sample.
inline double gradientWeight(double c2, const Eigen::Vector3f& d) {
  return c2 / (c2 + static_cast<double>(d[1]) * d[1] + static_cast<double>(d[2]) * d[2]);
}

// The affine gain from host to target at these states (AffineLight's, with the exposures).
double pairAlpha(const FrameState& fh, const FrameState& ft, const Keyframe& host, const Keyframe& target) {
  return AffineLight::alpha(AffineLight{fh.a, fh.b}, AffineLight{ft.a, ft.b}, host.exposure, target.exposure);
}

// Per pattern pixel k the Jacobian of the residual with respect to a frame's 8 parameters is
// M_frame * z_k with z_k = (gx, gy, A_k, 1): the geometric part is the image gradient through
// the 2x6 projection Jacobian, shared by the whole pattern (DSO's approximation). So one
// observation accumulates only Z = sum w z z^T (4x4) and zr = sum w z r, and the 8x8 blocks
// follow as M Z M^T.
struct ObsLin {
  double energy = 0, sum_sq = 0;
  int n = 0;
  int bad = 0;  // tdist: pixels beyond the target's threshold
  Mat84 Mt;
  Vec4d md;  // depth: J_d,k = md^T z_k
  Vec4d mc;  // focal log-scale: J_c,k = mc^T z_k (the pattern moves with the centre)
  Mat4d Z;
  Vec4d zr;
};

struct PairPose {
  Mat3 R;  // R_target_host
  Vec3 t;
};

// A target keyframe's t-distribution (robust tdist) and its outlier threshold on the
// gradient-weighted residual.
struct TargetT {
  StudentT t;
  double threshold = 0;
  double out_energy = 0;  // energy of a pixel at the threshold
};

// One observation at a pyramid level: `cam` is the level-0 camera (the point's ray), `camL` and
// `L` the target's level, `host_i` the host's pattern intensities at that level.
bool evalObs(const MapPoint& p, const float* host_i, const Keyframe& host, const Keyframe& target, const FrameState& fh,
             const FrameState& ft, const PairPose& pp, const PinholeCamera& cam, const PinholeCamera& camL,
             const PyramidLevel& L, const BundleAdjustmentOptions& o, bool lin, ObsLin* out,
             const TargetT* tt = nullptr, float* weighted_residuals = nullptr) {
  const Mat3& R = pp.R;
  const Vec3& t = pp.t;
  const Vec3 ray = cam.unproject(Vec2(p.u, p.v));
  const double rho = p.idepth;
  const Vec3 pt = R * ray + t * rho;  // = rho * p_t
  if (pt.z() <= 1e-6) return false;
  const double iz = 1.0 / pt.z();
  const double u = camL.fx * pt.x() * iz + camL.cx, v = camL.fy * pt.y() * iz + camL.cy;
  if (!(u > 3 && v > 3 && u < L.width - 4 && v < L.height - 4)) return false;
  const double alpha = pairAlpha(fh, ft, host, target);
  const double c2 = o.gradient_weight_c * o.gradient_weight_c;
  const float fu = static_cast<float>(u), fv = static_cast<float>(v);
  out->energy = 0;
  out->sum_sq = 0;
  out->n = 0;
  out->bad = 0;
  if (lin) {
    out->Z.setZero();
    out->zr.setZero();
  }
  for (int k = 0; k < kPatternSize; ++k) {
    const Eigen::Vector3f d = interpolateDI(L.data(), fu + kPattern[k][0], fv + kPattern[k][1], L.width);
    const double Ih = host_i[k];
    const double r = d[0] - ft.b - alpha * (Ih - fh.b);
    const double wg = gradientWeight(c2, d);
    double w;
    if (tt || weighted_residuals) {
      // The t models the gradient-weighted residual e = sqrt(wg) r (DSM); its energy E(e) has
      // d E / d r = 2 wg w_t(e) r, so the IRLS weight on r is wg w_t(e).
      const double e = std::sqrt(wg) * r;
      if (weighted_residuals) weighted_residuals[k] = static_cast<float>(e);
      if (tt) {
        out->energy += tt->t.energy(e);
        if (std::abs(e) > tt->threshold) ++out->bad;
      }
      w = tt ? wg * tt->t.weight(e) : wg;
    } else {
      const double ar = std::abs(r);
      const double wh = ar < o.huber_px ? 1.0 : o.huber_px / ar;
      out->energy += wg * (ar < o.huber_px ? r * r : o.huber_px * (2 * ar - o.huber_px));
      w = wg * wh;
    }
    out->sum_sq += r * r;
    ++out->n;
    if (!lin) continue;
    const Vec4d z(d[1], d[2], -alpha * (Ih - fh.b), 1.0);
    out->Z.noalias() += (w * z) * z.transpose();
    out->zr.noalias() += (w * r) * z;
  }
  if (!lin) return true;
  const double X = pt.x() * iz, Y = pt.y() * iz;
  const double idz = rho * iz;  // 1 / z_t
  Eigen::Matrix<double, 2, 3> Jproj;
  Jproj << camL.fx * idz, 0, -camL.fx * X * idz, 0, camL.fy * idz, -camL.fy * Y * idz;
  const Vec3 p_t = pt / rho;
  Eigen::Matrix<double, 3, 6> dpt_dt;
  dpt_dt.leftCols<3>().setIdentity();
  dpt_dt.rightCols<3>() = -hat(p_t);
  const Vec3 dpt_drho = -R * ray / (rho * rho);
  out->Mt.setZero();
  out->Mt.topLeftCorner<6, 2>() = (Jproj * dpt_dt).transpose();
  // Target: r = I_t - b_t - alpha (I_h - b_h); d r / d a_t = -alpha (I_h - b_h) = z[2]; d r / d b_t = -1.
  out->Mt(6, 2) = 1.0;
  out->Mt(7, 3) = -1.0;
  // The host's Jacobian is the target's times hostFromTarget() of the pair.
  out->md.setZero();
  out->md.head<2>() = Jproj * dpt_drho;
  // Focal lengths scaled by exp(c) (cx, cy fixed): the host ray's x and y scale by exp(-c), the
  // projection's by exp(c).
  const Vec3 dpt_dc = -R * Vec3(ray.x(), ray.y(), 0.0);
  out->mc.setZero();
  out->mc[0] = camL.fx * X + camL.fx * iz * (dpt_dc.x() - X * dpt_dc.z());
  out->mc[1] = camL.fy * Y + camL.fy * iz * (dpt_dc.y() - Y * dpt_dc.z());
  return true;
}

// J_host = J_target * A for every observation of a (host, target) pair, with
// A = diag(-Adj(T_target_host), -1, -alpha): perturbing the host's pose on the left is
// perturbing T_target_host on the right by the inverse, and the host's (a, b) enter the residual
// as -1 and -alpha times the target's. So the BA accumulates each pair's target-side system once
// and maps it to the host's blocks per pair, not per observation (as DSO does).
Mat8 hostFromTarget(const PairPose& pp, double alpha) {
  Mat8 A = Mat8::Zero();
  A.topLeftCorner<3, 3>() = -pp.R;
  A.block<3, 3>(0, 3) = -hat(pp.t) * pp.R;
  A.block<3, 3>(3, 3) = -pp.R;
  A(6, 6) = -1.0;
  A(7, 7) = -alpha;
  return A;
}

// Starts loading the target image rows an observation will sample (rows v-2..v+3 of the DSO
// pattern with its bilinear neighbours). Sampling the targets is latency-bound: the loads of the
// next point are issued while the current one is computed.
inline void prefetchObs(const MapPoint& p, const PairPose& pp, const PinholeCamera& cam, const PinholeCamera& camL,
                        const PyramidLevel& L) {
  const Vec3 pt = pp.R * cam.unproject(Vec2(p.u, p.v)) + pp.t * static_cast<double>(p.idepth);
  if (pt.z() <= 1e-6) return;
  const double u = camL.fx * pt.x() / pt.z() + camL.cx, v = camL.fy * pt.y() / pt.z() + camL.cy;
  if (!(u > 3 && v > 3 && u < L.width - 4 && v < L.height - 4)) return;
  const Eigen::Vector3f* base = L.data();
  const int iu = static_cast<int>(u), iv = static_cast<int>(v);
  for (int r = -2; r <= 3; ++r) {
    const Eigen::Vector3f* row = base + static_cast<size_t>(iv + r) * L.width;
    __builtin_prefetch(row + iu - 2);
    __builtin_prefetch(row + iu + 3);
  }
}

struct PRef {
  int host;
  MapPoint* p;
};

// Linearisation of one point: its contributions to the frame system and its depth terms.
struct PointLin {
  double Hdd = 0, bd = 0;
  double Hdc = 0;  // d^2E / d depth d focal (with the focal variable)
  std::vector<std::pair<int, Vec8>> Hfd;  // (variable frame, d^2E / d frame d depth)
};

constexpr size_t kChunk = 256;  // fixed chunks: the sums do not depend on thread scheduling
}  // namespace

ObservationJacobian observationJacobian(const MapPoint& p, const Keyframe& host, const Keyframe& target,
                                        const PinholeCamera& cam, const BundleAdjustmentOptions& o) {
  return observationJacobian(p, p.idepth, host, host.T_world_cam, host.light, target, target.T_world_cam, target.light,
                             cam, o);
}

ObservationJacobian observationJacobian(const MapPoint& point, double idepth, const Keyframe& host, const SE3& T_world_host,
                                        const AffineLight& light_host, const Keyframe& target, const SE3& T_world_target,
                                        const AffineLight& light_target, const PinholeCamera& cam,
                                        const BundleAdjustmentOptions& o) {
  // The same state, pair pose and evalObs as bundleAdjust; the per-pixel rows are expanded from
  // evalObs's reduced form J_k = M * z_k with z_k as evalObs builds it.
  ObservationJacobian out;
  MapPoint p = point;
  p.idepth = static_cast<float>(idepth);
  const FrameState fh{T_world_host.inverse(), light_host.a, light_host.b};
  const FrameState ft{T_world_target.inverse(), light_target.a, light_target.b};
  const SE3 T_th = ft.T_cw * fh.T_cw.inverse();
  const PairPose pp{T_th.rotation(), T_th.translation()};
  ObsLin ol;
  if (!evalObs(p, p.intensity.data(), host, target, fh, ft, pp, cam, cam, target.pyramid.level(0), o, true, &ol)) return out;
  out.valid = true;
  out.energy = ol.energy;
  out.sum_sq = ol.sum_sq;
  const double c2 = o.gradient_weight_c * o.gradient_weight_c;
  const Vec3 pt = pp.R * cam.unproject(Vec2(p.u, p.v)) + pp.t * static_cast<double>(p.idepth);
  const double u = cam.fx * pt.x() / pt.z() + cam.cx, v = cam.fy * pt.y() / pt.z() + cam.cy;
  const PyramidLevel& L = target.pyramid.level(0);
  const double alpha = pairAlpha(fh, ft, host, target);
  const Mat8 A = hostFromTarget(pp, alpha);
  for (int k = 0; k < kPatternSize; ++k) {
    const Eigen::Vector3f d = interpolateDI(L.data(), static_cast<float>(u) + kPattern[k][0], static_cast<float>(v) + kPattern[k][1], L.width);
    const double Ih = p.intensity[static_cast<size_t>(k)];
    out.residuals[k] = d[0] - ft.b - alpha * (Ih - fh.b);
    out.grad_weight[k] = gradientWeight(c2, d);
    const Vec4d z(d[1], d[2], -alpha * (Ih - fh.b), 1.0);
    out.J_target.row(k) = (ol.Mt * z).transpose();
    out.J_host.row(k) = out.J_target.row(k) * A;
    out.J_idepth[k] = ol.md.dot(z);
    out.J_focal[k] = ol.mc.dot(z);
  }
  return out;
}

BundleAdjustmentReport bundleAdjust(const std::vector<Keyframe*>& window, const PinholeCamera& cam_given,
                                    const BundleAdjustmentOptions& o, size_t targets_only, double* focal_log_scale) {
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
  // With a focal variable it is the last one: the log of the focal lengths' scale relative to the
  // given calibration (fx, fy times exp(c); cx, cy as given), with a prior towards 0.
  const bool with_focal = focal_log_scale != nullptr && o.focal_prior > 0;
  double fc = focal_log_scale ? *focal_log_scale : 0.0;
  bool focal_frozen = false;
  const int NF = 8 * nv;
  const int N = NF + (with_focal ? 1 : 0);

  std::vector<PRef> pts;
  const int n_hosts = nf - static_cast<int>(std::min(targets_only, window.size()));
  for (int h = 0; h < n_hosts; ++h)
    for (MapPoint& p : W(h).points)
      if (!p.outlier) pts.push_back({h, &p});
  rep.points = static_cast<int>(pts.size());
  const size_t np = pts.size();
  const size_t nchunks = (np + kChunk - 1) / kChunk;
  std::vector<float> idepth(np);
  for (size_t i = 0; i < np; ++i) idepth[i] = pts[i].p->idepth;
  // Observation mask per point and target: decided once, at the initial state (observations
  // with a large residual there are outliers for the whole call).
  std::vector<std::vector<char>> active(np, std::vector<char>(static_cast<size_t>(nf), 0));

  // Coarse to fine (DSM): the levels above 0 first, each with its own observation mask, on the
  // host intensities and target images of that level.
  int top = o.coarse_levels;
  for (int i = 0; i < nf; ++i) top = std::min(top, W(i).pyramid.levels() - 1);
  top = std::max(top, 0);
  int level = 0;
  std::vector<std::array<float, kPatternSize>> hostI;  // at a coarse level (level 0: the points' own)
  auto hostIntensities = [&](size_t i) { return level == 0 ? pts[i].p->intensity.data() : hostI[i].data(); };
  auto setLevel = [&](int l) {
    level = l;
    if (l == 0) return;
    hostI.resize(np);
    const float sc = 1.0f / static_cast<float>(1 << l);
    for (size_t i = 0; i < np; ++i) {
      const MapPoint& p = *pts[i].p;
      const PyramidLevel& H = W(pts[i].host).pyramid.level(l);
      const float ul = (p.u + 0.5f) * sc - 0.5f, vl = (p.v + 0.5f) * sc - 0.5f;
      for (int k = 0; k < kPatternSize; ++k) {
        const float x = std::clamp(ul + static_cast<float>(kPattern[k][0]), 0.f, static_cast<float>(H.width) - 2.f);
        const float y = std::clamp(vl + static_cast<float>(kPattern[k][1]), 0.f, static_cast<float>(H.height) - 2.f);
        hostI[i][static_cast<size_t>(k)] = interpolateDI(H.data(), x, y, H.width)[0];
      }
    }
  };
  // Pose of every host in every target's camera (index t * nf + h) at the states S.
  auto pairPoses = [&](const std::vector<FrameState>& S) {
    std::vector<PairPose> pair(static_cast<size_t>(nf * nf));
    for (int h = 0; h < nf; ++h)
      for (int t = 0; t < nf; ++t) {
        const SE3 T_th = S[static_cast<size_t>(t)].T_cw * S[static_cast<size_t>(h)].T_cw.inverse();
        pair[static_cast<size_t>(t * nf + h)] = {T_th.rotation(), T_th.translation()};
      }
    return pair;
  };
  // Robust tdist: a t per target keyframe on the gradient-weighted residuals of the observations
  // into it (fitTargets: at level 0 once per keyframe, at coarse levels in every call), held
  // during the level (it defines the objective); a target with few residuals of its own takes the
  // fit of all the new ones together.
  const bool tdist = o.robust == "tdist";
  std::vector<TargetT> tts(static_cast<size_t>(nf));
  auto targetT = [&](int t) -> const TargetT* { return tdist ? &tts[static_cast<size_t>(t)] : nullptr; };
  auto obsOk = [&](const ObsLin& ol) {
    return tdist ? ol.bad <= o.max_bad_share * ol.n : ol.energy <= o.outlier_rms * o.outlier_rms * ol.n;
  };
  auto leftImageEnergy = [&](int t) {
    return tdist ? tts[static_cast<size_t>(t)].out_energy * kPatternSize : o.outlier_rms * o.outlier_rms * kPatternSize;
  };
  auto fitTargets = [&]() {
    // At level 0 a keyframe's t is fitted once, in the first BA it is a target of (DSM), and kept
    // in the keyframe; coarse levels are fitted in every call.
    std::vector<char> need(static_cast<size_t>(nf), 0);
    bool any = false;
    for (int t = 0; t < nf; ++t) {
      need[static_cast<size_t>(t)] = level > 0 || !(W(t).residual_t.nu > 0);
      any = any || need[static_cast<size_t>(t)];
    }
    if (any) {
      const PinholeCamera cam = cam_given.withFocalScale(std::exp(fc));
      const PinholeCamera camL = cam.scaled(level);
      const std::vector<PairPose> pair = pairPoses(st);
      std::vector<std::vector<std::vector<float>>> res(nchunks, std::vector<std::vector<float>>(static_cast<size_t>(nf)));
      tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
        ObsLin ol;
        float e[kPatternSize];
        for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
          const int h = pts[i].host;
          MapPoint p = *pts[i].p;
          p.idepth = idepth[i];
          for (int t = 0; t < nf; ++t) {
            if (t == h || !need[static_cast<size_t>(t)]) continue;
            if (evalObs(p, hostIntensities(i), W(h), W(t), st[static_cast<size_t>(h)], st[static_cast<size_t>(t)],
                        pair[static_cast<size_t>(t * nf + h)], cam, camL, W(t).pyramid.level(level), o, false, &ol, nullptr, e))
              res[c][static_cast<size_t>(t)].insert(res[c][static_cast<size_t>(t)].end(), e, e + kPatternSize);
          }
        }
      });
      StudentTFitOptions fo;
      fo.outlier_range = 255.0;
      fo.max_iterations = 30;
      fo.tolerance = 1e-2;
      std::vector<std::vector<float>> per(static_cast<size_t>(nf));
      std::vector<float> all;
      for (int t = 0; t < nf; ++t) {
        if (!need[static_cast<size_t>(t)]) continue;
        for (size_t c = 0; c < nchunks; ++c)
          per[static_cast<size_t>(t)].insert(per[static_cast<size_t>(t)].end(), res[c][static_cast<size_t>(t)].begin(), res[c][static_cast<size_t>(t)].end());
        std::vector<float> sub = per[static_cast<size_t>(t)];
        evenSubsample(sub, 1000);
        all.insert(all.end(), sub.begin(), sub.end());
      }
      // A target with few residuals of its own takes the fit of all the new ones together.
      evenSubsample(all, 4000);
      const StudentTFit pooled = fitStudentT(all, fo);
      const StudentT pooled_t = pooled.ok ? pooled.dist : StudentT{};
      for (int t = 0; t < nf; ++t) {
        if (!need[static_cast<size_t>(t)]) continue;
        std::vector<float>& v = per[static_cast<size_t>(t)];
        evenSubsample(v, 1500);
        const StudentTFit f = v.size() >= 400 ? fitStudentT(v, fo, pooled_t) : StudentTFit{};
        tts[static_cast<size_t>(t)].t = f.ok ? f.dist : pooled_t;
        if (level == 0) W(t).residual_t = tts[static_cast<size_t>(t)].t;
      }
    }
    for (int t = 0; t < nf; ++t) {
      TargetT& tt = tts[static_cast<size_t>(t)];
      if (!need[static_cast<size_t>(t)]) tt.t = W(t).residual_t;
      tt.threshold = tt.t.quantile(o.inlier_percentile);
      tt.out_energy = tt.t.energy(tt.threshold);
    }
    if (level == 0) {
      rep.tdist.resize(static_cast<size_t>(nf));
      for (int t = 0; t < nf; ++t) rep.tdist[static_cast<size_t>(t)] = tts[static_cast<size_t>(t)].t;
    }
  };
  // One pass over all observations at a state gives everything an LM step needs: the energy,
  // the frame system, the depth terms per point, and each point's agreement counts
  // for the outlier decision. The memory traffic of sampling the target images dominates the
  // cost, so the energy of a trial step and the linearisation for the next are one pass.
  struct Pass {
    double energy = 0, sum_sq = 0;
    int n = 0;
    Eigen::MatrixXd H;  // frame system (without priors)
    Eigen::VectorXd g;
    std::vector<PointLin> plin;
    std::vector<int> good, seen;
  };
  auto evaluate = [&](const std::vector<FrameState>& S, const std::vector<float>& ids, double c_state, bool set_mask, Pass& P) {
    const PinholeCamera cam = cam_given.withFocalScale(std::exp(c_state));
    const PinholeCamera camL = cam.scaled(level);
    const std::vector<PairPose> pair = pairPoses(S);
    std::vector<Mat8> A(static_cast<size_t>(nf * nf), Mat8::Zero());
    for (int h = 0; h < nf; ++h)
      for (int t = 0; t < nf; ++t) {
        if (h == t) continue;
        const double alpha = pairAlpha(S[static_cast<size_t>(h)], S[static_cast<size_t>(t)], W(h), W(t));
        A[static_cast<size_t>(h * nf + t)] = hostFromTarget(pair[static_cast<size_t>(t * nf + h)], alpha);
      }
    // Per chunk and (host, target) pair: the target-side system of that pair's observations.
    std::vector<std::vector<Mat8>> Hp(nchunks, std::vector<Mat8>(static_cast<size_t>(nf * nf), Mat8::Zero()));
    std::vector<std::vector<Vec8>> gp(nchunks, std::vector<Vec8>(static_cast<size_t>(nf * nf), Vec8::Zero()));
    // With the focal variable: per chunk and pair the target-side coupling to it, and its own terms.
    std::vector<std::vector<Vec8>> hcp(with_focal ? nchunks : 0, std::vector<Vec8>(static_cast<size_t>(nf * nf), Vec8::Zero()));
    std::vector<double> Hcc(nchunks, 0.0), gcc(nchunks, 0.0);
    P.plin.assign(np, PointLin());
    P.good.assign(np, 0);
    P.seen.assign(np, 0);
    std::vector<double> Ec(nchunks, 0.0), SQc(nchunks, 0.0);
    std::vector<int> Nc(nchunks, 0);
    tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
      ObsLin ol;
      for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
        const int h = pts[i].host;
        const int vh = var[static_cast<size_t>(h)];
        MapPoint p = *pts[i].p;
        p.idepth = ids[i];
        if (i + 1 < np) {
          MapPoint q = *pts[i + 1].p;
          q.idepth = ids[i + 1];
          const int hq = pts[i + 1].host;
          for (int t = 0; t < nf; ++t)
            if (t != hq && (set_mask || active[i + 1][static_cast<size_t>(t)]))
              prefetchObs(q, pair[static_cast<size_t>(t * nf + hq)], cam, camL, W(t).pyramid.level(level));
        }
        PointLin& pl = P.plin[i];
        Vec8 Jhd_sum = Vec8::Zero();
        for (int t = 0; t < nf; ++t) {
          if (t == h) continue;
          char& act = active[i][static_cast<size_t>(t)];
          if (!set_mask && !act) {
            // Not part of the problem, but counted for the outlier decision.
            if (evalObs(p, hostIntensities(i), W(h), W(t), S[static_cast<size_t>(h)], S[static_cast<size_t>(t)], pair[static_cast<size_t>(t * nf + h)],
                        cam, camL, W(t).pyramid.level(level), o, false, &ol, targetT(t))) {
              ++P.seen[i];
              if (obsOk(ol)) ++P.good[i];
            }
            continue;
          }
          if (!evalObs(p, hostIntensities(i), W(h), W(t), S[static_cast<size_t>(h)], S[static_cast<size_t>(t)], pair[static_cast<size_t>(t * nf + h)],
                       cam, camL, W(t).pyramid.level(level), o, true, &ol, targetT(t))) {
            if (act) Ec[c] += leftImageEnergy(t);  // left the image: a constant penalty
            continue;
          }
          ++P.seen[i];
          const bool ok = obsOk(ol);
          if (ok) ++P.good[i];
          if (set_mask) act = ok ? 1 : 0;
          if (!act) continue;
          Ec[c] += ol.energy;
          SQc[c] += ol.sum_sq;
          Nc[c] += ol.n;
          const int vt = var[static_cast<size_t>(t)];
          const size_t pr = static_cast<size_t>(h * nf + t);
          if (vh >= 0 || vt >= 0) {
            Hp[c][pr].noalias() += ol.Mt * (ol.Z * ol.Mt.transpose());
            gp[c][pr].noalias() += ol.Mt * ol.zr;
          }
          const Vec4d Zmd = ol.Z * ol.md;
          const Vec8 Jtd = ol.Mt * Zmd;
          if (with_focal) {
            const Vec4d Zmc = ol.Z * ol.mc;
            Hcc[c] += ol.mc.dot(Zmc);
            gcc[c] += ol.mc.dot(ol.zr);
            if (vh >= 0 || vt >= 0) hcp[c][pr].noalias() += ol.Mt * Zmc;
            pl.Hdc += ol.md.dot(Zmc);
          }
          if (vt >= 0) pl.Hfd.push_back({vt, Jtd});
          if (vh >= 0) Jhd_sum.noalias() += A[pr].transpose() * Jtd;
          pl.Hdd += ol.md.dot(Zmd);
          pl.bd += ol.md.dot(ol.zr);
        }
        if (vh >= 0) pl.Hfd.push_back({vh, Jhd_sum});
      }
    });
    // Pairs to frame blocks: H_tt += Hp, H_hh += A^T Hp A, H_ht += A^T Hp (summed in chunk order).
    P.H = Eigen::MatrixXd::Zero(N, N);
    P.g = Eigen::VectorXd::Zero(N);
    for (int h = 0; h < nf; ++h)
      for (int t = 0; t < nf; ++t) {
        const int vh = var[static_cast<size_t>(h)], vt = var[static_cast<size_t>(t)];
        if (h == t || (vh < 0 && vt < 0)) continue;
        const size_t pr = static_cast<size_t>(h * nf + t);
        Mat8 Hs = Mat8::Zero();
        Vec8 gs = Vec8::Zero();
        for (size_t c = 0; c < nchunks; ++c) { Hs += Hp[c][pr]; gs += gp[c][pr]; }
        const Mat8& Ap = A[pr];
        if (with_focal) {
          Vec8 hc = Vec8::Zero();
          for (size_t c = 0; c < nchunks; ++c) hc += hcp[c][pr];
          if (vt >= 0) { P.H.block<8, 1>(8 * vt, NF) += hc; P.H.block<1, 8>(NF, 8 * vt) += hc.transpose(); }
          if (vh >= 0) {
            const Vec8 hh = Ap.transpose() * hc;
            P.H.block<8, 1>(8 * vh, NF) += hh;
            P.H.block<1, 8>(NF, 8 * vh) += hh.transpose();
          }
        }
        if (vt >= 0) {
          P.H.block<8, 8>(8 * vt, 8 * vt) += Hs;
          P.g.segment<8>(8 * vt) += gs;
        }
        if (vh >= 0) {
          P.H.block<8, 8>(8 * vh, 8 * vh) += Ap.transpose() * Hs * Ap;
          P.g.segment<8>(8 * vh) += Ap.transpose() * gs;
        }
        if (vh >= 0 && vt >= 0) {
          const Mat8 Hht = Ap.transpose() * Hs;
          P.H.block<8, 8>(8 * vh, 8 * vt) += Hht;
          P.H.block<8, 8>(8 * vt, 8 * vh) += Hht.transpose();
        }
      }
    ++rep.passes;
    P.energy = 0;
    P.sum_sq = 0;
    P.n = 0;
    for (size_t c = 0; c < nchunks; ++c) { P.energy += Ec[c]; P.sum_sq += SQc[c]; P.n += Nc[c]; }
    if (with_focal) {
      for (size_t c = 0; c < nchunks; ++c) { P.H(NF, NF) += Hcc[c]; P.g[NF] += gcc[c]; }
      P.energy += o.focal_prior * c_state * c_state;
    }
    for (int f = 0; f < nf; ++f)
      P.energy += o.affine_prior_a * S[static_cast<size_t>(f)].a * S[static_cast<size_t>(f)].a +
                  o.affine_prior_b * S[static_cast<size_t>(f)].b * S[static_cast<size_t>(f)].b;
  };
  auto rmsOf = [](const Pass& P) { return P.n ? std::sqrt(P.sum_sq / P.n) : 0.0; };

  Pass cur;
  for (int lvl = top; lvl >= 0; --lvl) {
    setLevel(lvl);
    if (lvl < top)
      for (auto& a : active) std::fill(a.begin(), a.end(), 0);
    if (tdist) fitTargets();
    evaluate(st, idepth, fc, true, cur);
    if (lvl == top) {
      rep.initial_rms = rmsOf(cur);
      rep.initial_energy = cur.energy;
    }
    rep.residuals = cur.n;
    rep.final_rms = rmsOf(cur);
    rep.final_energy = cur.energy;
    double lambda = 1e-4;
    const int iterations = lvl == 0 ? o.iterations : o.coarse_iterations;
    for (int it = 0; it < iterations; ++it) {
      Eigen::MatrixXd H = cur.H;
      Eigen::VectorXd g = cur.g;
      for (int f = 0; f < nf; ++f) {
        const int vf = var[static_cast<size_t>(f)];
        if (vf < 0) continue;
        H(8 * vf + 6, 8 * vf + 6) += o.affine_prior_a;
        H(8 * vf + 7, 8 * vf + 7) += o.affine_prior_b;
        g[8 * vf + 6] += o.affine_prior_a * st[static_cast<size_t>(f)].a;
        g[8 * vf + 7] += o.affine_prior_b * st[static_cast<size_t>(f)].b;
      }
      if (with_focal) {
        H(NF, NF) += o.focal_prior;
        g[NF] += o.focal_prior * fc;
      }
      bool accepted = false;
      // Damping retries: several on the first iteration; later a rejected step means the window is
      // converged as far as this linearisation can take it.
      const int attempts = it == 0 ? 5 : o.later_attempts;
      for (int attempt = 0; attempt < attempts && !accepted; ++attempt) {
        // Schur complement of the depths (per chunk, summed in order).
        std::vector<Eigen::MatrixXd> Sc(nchunks, Eigen::MatrixXd::Zero(N, N));
        std::vector<Eigen::VectorXd> sc(nchunks, Eigen::VectorXd::Zero(N));
        tbb::parallel_for(size_t(0), nchunks, [&](size_t c) {
          for (size_t i = c * kChunk; i < std::min(np, (c + 1) * kChunk); ++i) {
            const PointLin& pl = cur.plin[i];
            if (pl.Hdd < 1e-10) continue;
            const double hd = pl.Hdd * (1.0 + lambda);
            for (const auto& [fa, va] : pl.Hfd) {
              sc[c].segment<8>(8 * fa).noalias() += va * (pl.bd / hd);
              for (const auto& [fb, vb] : pl.Hfd) Sc[c].block<8, 8>(8 * fa, 8 * fb).noalias() += va * (vb.transpose() / hd);
              if (with_focal) {
                Sc[c].block<8, 1>(8 * fa, NF).noalias() += va * (pl.Hdc / hd);
                Sc[c].block<1, 8>(NF, 8 * fa).noalias() += va.transpose() * (pl.Hdc / hd);
              }
            }
            if (with_focal) {
              Sc[c](NF, NF) += pl.Hdc * pl.Hdc / hd;
              sc[c][NF] += pl.Hdc * pl.bd / hd;
            }
          }
        });
        Eigen::MatrixXd Hs = H;
        Eigen::VectorXd gs = g;
        for (size_t c = 0; c < nchunks; ++c) { Hs -= Sc[c]; gs -= sc[c]; }
        if (with_focal && lvl == 0 && it == 0 && attempt == 0) {
          // What the window knows of the focal scale with every other variable free: its
          // marginal information (the Schur complement of the frames in the depth-reduced system,
          // without the focal priors).
          Eigen::MatrixXd Hff = Hs.topLeftCorner(NF, NF);
          for (int k = 0; k < NF; ++k) Hff(k, k) += 1e-9 + 1e-6 * Hff(k, k);
          const Eigen::VectorXd hfc = Hs.block(0, NF, NF, 1);
          rep.focal_information = Hs(NF, NF) - o.focal_prior - hfc.dot(Hff.ldlt().solve(hfc));
          focal_frozen = !(rep.focal_information >= o.focal_min_information);
        }
        if (with_focal && focal_frozen) {
          // Too little of it in this window: the focal scale stays as it is.
          Hs.row(NF).setZero();
          Hs.col(NF).setZero();
          Hs(NF, NF) = 1.0;
          gs[NF] = 0.0;
        }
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
          const PointLin& pl = cur.plin[i];
          double nid = idepth[i];
          if (pl.Hdd >= 1e-10) {
            double s = pl.bd;
            for (const auto& [fa, va] : pl.Hfd) s += va.dot(dx.segment<8>(8 * fa));
            if (with_focal) s += pl.Hdc * dx[NF];
            nid += -s / (pl.Hdd * (1.0 + lambda));
          }
          if (!(nid > 1e-4)) nid = std::max(1e-4, 0.5 * static_cast<double>(idepth[i]));
          idn[i] = static_cast<float>(nid);
        }
        const double fc_new = with_focal ? fc + dx[NF] : fc;
        Pass trial;
        evaluate(st_new, idn, fc_new, false, trial);
        if (trial.energy < cur.energy) {
          accepted = true;
          const double rel = (cur.energy - trial.energy) / std::max(cur.energy, 1e-12);
          st = std::move(st_new);
          idepth = std::move(idn);
          fc = fc_new;
          cur = std::move(trial);
          rep.final_rms = rmsOf(cur);
          rep.final_energy = cur.energy;
          lambda = std::max(lambda * 0.5, 1e-7);
          if (rel < o.min_relative_decrease) it = iterations;  // converged
        } else {
          lambda *= 4;
        }
      }
      if (lvl == 0) rep.iterations = std::min(it + 1, iterations);
      if (!accepted) break;
    }
  }
  if (with_focal) *focal_log_scale = fc;
  for (int f = 0; f < nf; ++f) {
    if (var[static_cast<size_t>(f)] < 0) continue;
    Keyframe& k = W(f);
    k.T_world_cam = st[static_cast<size_t>(f)].T_cw.inverse();
    k.light.a = st[static_cast<size_t>(f)].a;
    k.light.b = st[static_cast<size_t>(f)].b;
  }
  // Outlier points: fewer than half of the keyframes that see them agree at the final state
  // (the counts of the last accepted pass, which was evaluated at exactly that state).
  for (size_t i = 0; i < np; ++i) {
    MapPoint& p = *pts[i].p;
    p.idepth = idepth[i];
    p.observations = cur.good[i];
    if (cur.seen[i] > 0 && cur.good[i] * 2 < cur.seen[i]) {
      p.outlier = true;
      ++rep.outliers_removed;
    }
  }
  return rep;
}

}  // namespace dsmloop
