#include "dsmloop/mapping/corner_depths.h"

#include <cmath>

namespace dsmloop {

std::vector<double> cornerDepths(const Keyframe& kf, const std::vector<const Keyframe*>& hosts, const PinholeCamera& camera,
                                 double radius_px) {
  std::vector<double> out(kf.corners.size(), 0.0);
  for (const MapPoint& p : kf.points)
    if (p.is_corner && !p.outlier && p.idepth > 0 && p.corner_index >= 0 && static_cast<size_t>(p.corner_index) < out.size())
      out[static_cast<size_t>(p.corner_index)] = p.idepth;
  if (radius_px <= 0 || camera.width <= 0 || camera.height <= 0) return out;
  // The hosts' points as an inverse-depth image of kf (0: none; the largest, i.e. nearest, wins).
  const int w = camera.width, h = camera.height;
  std::vector<float> idepth(static_cast<size_t>(w) * static_cast<size_t>(h), 0.0f);
  const SE3 T_kf_world = kf.T_world_cam.inverse();
  for (const Keyframe* host : hosts) {
    const SE3 T_kf_host = T_kf_world * host->T_world_cam;
    for (const MapPoint& p : host->points) {
      if (p.outlier || p.idepth <= 0) continue;
      const Vec3 X = T_kf_host * (camera.unproject(Vec2(p.u, p.v)) / p.idepth);
      if (X.z() <= 1e-9) continue;
      const Vec2 uv = camera.project(X);
      const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
      if (u < 0 || v < 0 || u >= w || v >= h) continue;
      float& d = idepth[static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u)];
      d = std::max(d, static_cast<float>(1.0 / X.z()));
    }
  }
  const int r = static_cast<int>(std::ceil(radius_px));
  const double r2 = radius_px * radius_px;
  for (size_t i = 0; i < kf.corners.size(); ++i) {
    if (out[i] > 0) continue;
    const int cu = static_cast<int>(std::lround(kf.corners[i].u)), cv = static_cast<int>(std::lround(kf.corners[i].v));
    double best = r2 + 1;
    for (int dv = -r; dv <= r; ++dv)
      for (int du = -r; du <= r; ++du) {
        const int u = cu + du, v = cv + dv;
        const double d2 = du * du + dv * dv;
        if (u < 0 || v < 0 || u >= w || v >= h || d2 > r2 || d2 >= best) continue;
        const float d = idepth[static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u)];
        if (d > 0) {
          best = d2;
          out[i] = d;
        }
      }
  }
  return out;
}

}  // namespace dsmloop
