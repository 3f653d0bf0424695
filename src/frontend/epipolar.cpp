#include "dsmloop/frontend/epipolar.h"

#include <algorithm>
#include <cmath>

namespace dsmloop {

void initCandidate(CandidatePoint& c, const PyramidLevel& host, float u, float v) {
  c.u = u;
  c.v = v;
  c.idepth_min = 0.0f;
  c.idepth_max = -1.0f;
  float gsum = 0;
  c.gxx = c.gxy = c.gyy = 0;
  for (int k = 0; k < kPatternSize; ++k) {
    const Eigen::Vector3f d = interpolateDI(host.data(), u + kPattern[k][0], v + kPattern[k][1], host.width);
    c.intensity[static_cast<size_t>(k)] = d[0];
    const float g2 = d[1] * d[1] + d[2] * d[2];
    c.weight[static_cast<size_t>(k)] = std::sqrt(1500.f / (1500.f + g2));
    gsum += g2;
    c.gxx += d[1] * d[1];
    c.gxy += d[1] * d[2];
    c.gyy += d[2] * d[2];
  }
  c.grad_sq = gsum / kPatternSize;
}

namespace {
inline bool inside(const PyramidLevel& L, float u, float v, float margin) {
  return u > margin && v > margin && u < L.width - 1 - margin && v < L.height - 1 - margin;
}

float patternEnergy(const CandidatePoint& c, const PyramidLevel& T, float u, float v, float alpha, float beta) {
  float e = 0;
  for (int k = 0; k < kPatternSize; ++k) {
    const float r = interpolateI(T.data(), u + kPattern[k][0], v + kPattern[k][1], T.width) -
                    (alpha * c.intensity[static_cast<size_t>(k)] + beta);
    e += r * r;
  }
  return e;
}
}  // namespace

EpipolarResult searchEpipolar(const CandidatePoint& c, const PinholeCamera& cam, const PyramidLevel& T,
                              const SE3& T_th, float alpha, float beta, const EpipolarOptions& opt) {
  EpipolarResult res;
  const Vec3 ray = cam.unproject(Vec2(c.u, c.v));
  const Mat3 R = T_th.rotation();
  const Vec3 t = T_th.translation();
  const Vec3 Rr = R * ray;
  const double id_min = std::max(0.0, static_cast<double>(c.idepth_min));
  const double id_max = c.idepth_max < 0 ? opt.idepth_max : static_cast<double>(c.idepth_max);
  // Point at inverse depth rho: p ~ Rr + t * rho.
  auto projectRho = [&](double rho, Vec2* uv) {
    const Vec3 p = Rr + t * rho;
    if (p.z() <= 1e-6) return false;
    *uv = Vec2(cam.fx * p.x() / p.z() + cam.cx, cam.fy * p.y() / p.z() + cam.cy);
    return true;
  };
  Vec2 a, b;
  if (!projectRho(id_min, &a)) return res.status = EpipolarStatus::OutOfImage, res;
  // Find the farthest rho in range that still projects in front of the camera.
  double rho_hi = id_max;
  while (!projectRho(rho_hi, &b) && rho_hi > id_min + 1e-6) rho_hi = 0.5 * (rho_hi + id_min);
  double len = (b - a).norm();
  res.length_px = static_cast<float>(len);
  if (t.norm() < 1e-9) return res.status = EpipolarStatus::NoBaseline, res;
  // The pattern only matches within about a pixel, so the line is sampled at every pixel. A
  // longer segment than max_search_px is cut at its near end (large inverse depths are the rare
  // ones); the point is searched again from the next keyframe.
  if (len > opt.max_search_px) {
    b = a + (b - a) * (opt.max_search_px / len);
    len = opt.max_search_px;
  }
  const int steps = std::max(2, static_cast<int>(std::ceil(len)));
  // Sample uniformly in pixels along the segment a->b.
  float best = 1e30f, second = 1e30f;
  int best_k = -1;
  std::vector<float> energies(static_cast<size_t>(steps + 1), 1e30f);
  for (int k = 0; k <= steps; ++k) {
    const double s = static_cast<double>(k) / steps;
    const Vec2 uv = a + s * (b - a);
    if (!inside(T, static_cast<float>(uv.x()), static_cast<float>(uv.y()), 3.f)) continue;
    energies[static_cast<size_t>(k)] = patternEnergy(c, T, static_cast<float>(uv.x()), static_cast<float>(uv.y()), alpha, beta);
  }
  for (int k = 0; k <= steps; ++k) {
    const float e = energies[static_cast<size_t>(k)];
    if (e < best) { best = e; best_k = k; }
  }
  if (best_k < 0) return res.status = EpipolarStatus::OutOfImage, res;
  for (int k = 0; k <= steps; ++k)
    if (std::abs(k - best_k) > 2) second = std::min(second, energies[static_cast<size_t>(k)]);
  // 1-D Gauss-Newton along the line direction.
  Vec2 dir = (b - a);
  if (dir.norm() < 1e-9) return res.status = EpipolarStatus::NoBaseline, res;
  dir.normalize();
  double s_px = static_cast<double>(best_k) / steps * len;
  for (int it = 0; it < 3; ++it) {
    const Vec2 uv = a + s_px * dir;
    double H = 0, g = 0;
    for (int k = 0; k < kPatternSize; ++k) {
      const float px = static_cast<float>(uv.x()) + kPattern[k][0], py = static_cast<float>(uv.y()) + kPattern[k][1];
      if (!inside(T, px, py, 1.f)) continue;
      const Eigen::Vector3f d = interpolateDI(T.data(), px, py, T.width);
      const double r = d[0] - (alpha * c.intensity[static_cast<size_t>(k)] + beta);
      const double J = d[1] * dir.x() + d[2] * dir.y();
      H += J * J;
      g += J * r;
    }
    if (H < 1e-6) break;
    const double step = std::clamp(-g / H, -0.5, 0.5);
    s_px += step;
    if (std::abs(step) < 1e-3) break;
  }
  const Vec2 uv = a + s_px * dir;
  if (!inside(T, static_cast<float>(uv.x()), static_cast<float>(uv.y()), 3.f)) return res.status = EpipolarStatus::OutOfImage, res;
  const float e_ref = patternEnergy(c, T, static_cast<float>(uv.x()), static_cast<float>(uv.y()), alpha, beta);
  res.energy = std::sqrt(std::min(e_ref, best) / kPatternSize);
  res.quality = second / std::max(best, 1e-6f);
  res.u = static_cast<float>(uv.x());
  res.v = static_cast<float>(uv.y());
  if (res.energy > opt.max_residual) return res.status = EpipolarStatus::BadMatch, res;
  // Inverse depth from a pixel on the line: solve the projection along the stronger axis.
  auto rhoAt = [&](const Vec2& q) {
    const double nx = (q.x() - cam.cx) / cam.fx, ny = (q.y() - cam.cy) / cam.fy;
    // nx = (Rr.x + t.x rho) / (Rr.z + t.z rho)  =>  rho = (Rr.x - nx Rr.z) / (nx t.z - t.x)
    const double dx = nx * t.z() - t.x(), dy = ny * t.z() - t.y();
    if (std::abs(dx * cam.fx) > std::abs(dy * cam.fy)) return (Rr.x() - nx * Rr.z()) / dx;
    return (Rr.y() - ny * Rr.z()) / dy;
  };
  const double rho = rhoAt(uv);
  // Uncertainty along the line: the pattern locates the match well along the line only as far
  // as its gradients point along it. With a = d^T G d (G the host's gradient structure, d the
  // unit line direction) and a + b = trace G (b the part across the line) the error grows as
  // (a + b) / a: pixel_error for gradients along the line, up to max_pixel_error for an edge that
  // runs along it (as DSO bounds it; the host's gradient directions stand for the target's,
  // rotations being small).
  const double ga = c.gxx * dir.x() * dir.x() + 2 * c.gxy * dir.x() * dir.y() + c.gyy * dir.y() * dir.y();
  const double trace_g = static_cast<double>(c.gxx) + c.gyy;
  double e_px = opt.max_pixel_error;
  if (ga > 1e-9) e_px = std::min(opt.max_pixel_error, opt.pixel_error * 0.5 * (1.0 + trace_g / ga));
  res.pixel_error = static_cast<float>(e_px);
  double r1 = rhoAt(uv - e_px * dir), r2 = rhoAt(uv + e_px * dir);
  if (r1 > r2) std::swap(r1, r2);
  res.idepth = static_cast<float>(rho);
  res.idepth_min = static_cast<float>(std::max(0.0, r1));
  res.idepth_max = static_cast<float>(std::max(r2, 1e-6));
  if (!(rho > 0) || !std::isfinite(rho)) return res.status = EpipolarStatus::BadMatch, res;
  res.status = res.quality >= opt.min_quality ? EpipolarStatus::Good : EpipolarStatus::BadMatch;
  return res;
}

}  // namespace dsmloop
