#include "dsmloop/synth/camera.h"

#include <cmath>
#include <stdexcept>

#include "dsmloop/util/options.h"

namespace dsmloop::synth {

void SynthCameraOptions::check() const {
  requireOption(width >= 8 && width <= 8192, "camera.width", "must be in [8, 8192]");
  requireOption(height >= 8 && height <= 8192, "camera.height", "must be in [8, 8192]");
  requireOption(static_cast<long>(width) * height <= 4096L * 4096L, "camera.width*height",
                "must be at most 4096 * 4096 pixels");
  requireOption(std::isfinite(fx) && fx > 0, "camera.fx", "must be > 0");
  requireOption(std::isfinite(fy) && fy > 0, "camera.fy", "must be > 0");
  requireOption(std::isfinite(cx) && std::isfinite(cy), "camera.cx/cy", "must be finite");
  requireOption(std::isfinite(rate_hz) && rate_hz > 0 && rate_hz <= 1000, "camera.rate_hz",
                "must be in (0, 1000]");
  requireOption(distortion.empty() || distortion.size() == 4 || distortion.size() == 5,
                "camera.distortion", "needs 0, 4 (k1 k2 p1 p2) or 5 (k1 k2 p1 p2 k3) values");
  for (double d : distortion) requireOption(std::isfinite(d), "camera.distortion", "must be finite");
}

Vec2 SynthCamera::distort(const Vec2& xy) const {
  if (opt_.distortion.empty()) return xy;
  const auto& d = opt_.distortion;
  const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d.size() > 4 ? d[4] : 0.0;
  const double x = xy.x(), y = xy.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
          y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y};
}

Vec2 SynthCamera::projectDistorted(const Vec3& p_cam) const {
  const Vec2 xd = distort(Vec2(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z()));
  return {opt_.fx * xd.x() + opt_.cx, opt_.fy * xd.y() + opt_.cy};
}

Vec3 SynthCamera::unprojectDistorted(const Vec2& uv) const {
  const Vec2 target((uv.x() - opt_.cx) / opt_.fx, (uv.y() - opt_.cy) / opt_.fy);
  if (opt_.distortion.empty()) return {target.x(), target.y(), 1.0};
  // Newton's method on distort(xy) = target with a numeric Jacobian.
  Vec2 xy = target;
  for (int it = 0; it < 50; ++it) {
    const Vec2 r = distort(xy) - target;
    if (r.norm() < 1e-14) break;
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (distort(xy + Vec2(h, 0)) - distort(xy - Vec2(h, 0))) / (2 * h);
    J.col(1) = (distort(xy + Vec2(0, h)) - distort(xy - Vec2(0, h))) / (2 * h);
    xy -= J.inverse() * r;
  }
  if (!xy.allFinite() || (distort(xy) - target).norm() > 1e-9)
    throw std::runtime_error("synth camera: distortion cannot be inverted at pixel (" +
                             std::to_string(uv.x()) + ", " + std::to_string(uv.y()) + ")");
  return {xy.x(), xy.y(), 1.0};
}

SynthCamera::SynthCamera(const SynthCameraOptions& options) : opt_(options) {
  opt_.check();
  const int w = opt_.width, h = opt_.height;
  // Rays on a grid one pixel larger than the image on every side, so that every pixel has
  // neighbours for its footprint.
  const int gw = w + 2, gh = h + 2;
  std::vector<Vec3> grid(static_cast<size_t>(gw) * gh);
  for (int y = 0; y < gh; ++y)
    for (int x = 0; x < gw; ++x) {
      Vec3 r;
      try {
        r = unprojectDistorted(Vec2(x - 1, y - 1));
      } catch (const std::runtime_error& e) {
        throw InputError(std::string("synth camera: ") + e.what() +
                         "; the distortion is not invertible over the image");
      }
      grid[static_cast<size_t>(y) * gw + x] = r.normalized();
    }
  rays_.resize(3 * static_cast<size_t>(w) * h);
  pixel_angle_.resize(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Vec3& r = grid[static_cast<size_t>(y + 1) * gw + x + 1];
      float* out = &rays_[3 * (static_cast<size_t>(y) * w + x)];
      out[0] = static_cast<float>(r.x());
      out[1] = static_cast<float>(r.y());
      out[2] = static_cast<float>(r.z());
      const Vec3& rl = grid[static_cast<size_t>(y + 1) * gw + x];
      const Vec3& rr = grid[static_cast<size_t>(y + 1) * gw + x + 2];
      const Vec3& ru = grid[static_cast<size_t>(y) * gw + x + 1];
      const Vec3& rd = grid[static_cast<size_t>(y + 2) * gw + x + 1];
      const double ax = 0.5 * (rr - rl).norm(), ay = 0.5 * (rd - ru).norm();
      pixel_angle_[static_cast<size_t>(y) * w + x] = static_cast<float>(std::sqrt(ax * ay));
    }
}

CameraCalibration SynthCamera::calibration() const {
  CameraCalibration c;
  c.width = opt_.width;
  c.height = opt_.height;
  c.fx = opt_.fx;
  c.fy = opt_.fy;
  c.cx = opt_.cx;
  c.cy = opt_.cy;
  c.model = opt_.distortion.empty() ? DistortionModel::None : DistortionModel::RadTan;
  c.distortion = opt_.distortion;
  c.T_body_cam = SE3();
  c.rate_hz = opt_.rate_hz;
  c.source = "synth";
  return c;
}

PinholeCamera SynthCamera::pinhole() const {
  PinholeCamera p;
  p.width = opt_.width;
  p.height = opt_.height;
  p.fx = opt_.fx;
  p.fy = opt_.fy;
  p.cx = opt_.cx;
  p.cy = opt_.cy;
  return p;
}

}  // namespace dsmloop::synth
