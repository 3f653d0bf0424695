// Camera models (pinhole + radial-tangential, equidistant fisheye, FOV/ATAN), their inverses, and
// the undistortion remap into a pinhole output camera.
#include "dsmloop/io/camera.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

#include "dsmloop/util/error.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

namespace {
std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string fmtNum(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}
}  // namespace

DistortionModel parseDistortionModel(const std::string& name) {
  const std::string n = lower(name);
  if (n == "none" || n == "pinhole" || n == "") return DistortionModel::None;
  if (n == "radtan" || n == "radial-tangential" || n == "radial_tangential" || n == "plumb_bob" ||
      n == "opencv")
    return DistortionModel::RadTan;
  if (n == "equidistant" || n == "equi" || n == "fisheye" || n == "kannala-brandt" ||
      n == "kannalabrandt" || n == "kb4")
    return DistortionModel::Equidistant;
  if (n == "fov" || n == "atan") return DistortionModel::Fov;
  throw InputError("unknown distortion model '" + name +
                   "' (expected none, radtan, equidistant or fov)");
}

std::string toString(DistortionModel m) {
  switch (m) {
    case DistortionModel::None: return "none";
    case DistortionModel::RadTan: return "radtan";
    case DistortionModel::Equidistant: return "equidistant";
    case DistortionModel::Fov: return "fov";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------
// PinholeCamera

PinholeCamera PinholeCamera::scaled(int level) const {
  if (level <= 0) return *this;
  const double s = 1.0 / static_cast<double>(1 << level);
  PinholeCamera c;
  c.width = width >> level;
  c.height = height >> level;
  c.fx = fx * s;
  c.fy = fy * s;
  // Pixel centres: pixel i of level l covers [i*2^l - 0.5, (i+1)*2^l - 0.5) of level 0.
  c.cx = (cx + 0.5) * s - 0.5;
  c.cy = (cy + 0.5) * s - 0.5;
  return c;
}

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = fx;
  k(1, 1) = fy;
  k(0, 2) = cx;
  k(1, 2) = cy;
  return k;
}

// ---------------------------------------------------------------------------------------------
// CameraCalibration

void CameraCalibration::check() const {
  const std::string src = source.empty() ? std::string("calibration") : source;
  auto fail = [&](const std::string& problem) { throw InputError(src, problem); };
  if (width <= 0 || height <= 0)
    fail("image size must be positive (got " + std::to_string(width) + "x" + std::to_string(height) + ")");
  if (width > kMaxSide || height > kMaxSide)
    fail("image size " + std::to_string(width) + "x" + std::to_string(height) + " is too large (at most " +
         std::to_string(kMaxSide) + " pixels a side)");
  if (!std::isfinite(fx) || !std::isfinite(fy) || !std::isfinite(cx) || !std::isfinite(cy))
    fail("intrinsics are not finite numbers");
  if (fx <= 0 || fy <= 0) fail("focal lengths must be positive (fx " + fmtNum(fx) + ", fy " + fmtNum(fy) + ")");
  for (double d : distortion)
    if (!std::isfinite(d)) fail("distortion coefficients are not finite numbers");
  const size_t n = distortion.size();
  switch (model) {
    case DistortionModel::None:
      for (double d : distortion)
        if (d != 0) fail("distortion model 'none' with non-zero distortion coefficients");
      break;
    case DistortionModel::RadTan:
      if (n != 4 && n != 5)
        fail("radtan distortion needs 4 or 5 coefficients (k1 k2 p1 p2 [k3]), got " + std::to_string(n));
      break;
    case DistortionModel::Equidistant:
      if (n != 4) fail("equidistant distortion needs 4 coefficients (k1 k2 k3 k4), got " + std::to_string(n));
      break;
    case DistortionModel::Fov:
      if (n != 1) fail("fov distortion needs 1 coefficient (w), got " + std::to_string(n));
      if (!(distortion[0] > 0 && distortion[0] < M_PI)) fail("fov distortion w must be in (0, pi), got " + fmtNum(distortion[0]));
      break;
  }
  if (!T_body_cam.isFinite()) fail("T_BS is not finite");
  if (!std::isfinite(rate_hz) || rate_hz < 0) fail("rate_hz must be a non-negative number");
}

namespace {
// Distortion in normalised coordinates: (x, y) on the z = 1 plane -> distorted normalised (xd, yd).
// RadTan: OpenCV's model.
Vec2 radtanDistort(const std::vector<double>& d, const Vec2& p, Eigen::Matrix2d* J = nullptr) {
  const double k1 = d[0], k2 = d[1], p1 = d[2], p2 = d[3], k3 = d.size() > 4 ? d[4] : 0.0;
  const double x = p.x(), y = p.y();
  const double x2 = x * x, y2 = y * y, xy = x * y, r2 = x2 + y2;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const Vec2 out(x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x2), y * radial + p1 * (r2 + 2 * y2) + 2 * p2 * xy);
  if (J) {
    const double dradial_dr2 = k1 + r2 * (2 * k2 + 3 * k3 * r2);
    const double drdx = dradial_dr2 * 2 * x, drdy = dradial_dr2 * 2 * y;
    (*J)(0, 0) = radial + x * drdx + 2 * p1 * y + p2 * 6 * x;
    (*J)(0, 1) = x * drdy + 2 * p1 * x + p2 * 2 * y;
    (*J)(1, 0) = y * drdx + p1 * 2 * x + 2 * p2 * y;
    (*J)(1, 1) = radial + y * drdy + p1 * 6 * y + 2 * p2 * x;
  }
  return out;
}

// theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8) (Kannala-Brandt as Kalibr/EuRoC use it).
double equiThetaD(const std::vector<double>& d, double theta, double* dthetad = nullptr) {
  const double t2 = theta * theta;
  const double poly = 1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3])));
  if (dthetad) *dthetad = 1 + t2 * (3 * d[0] + t2 * (5 * d[1] + t2 * (7 * d[2] + t2 * 9 * d[3])));
  return theta * poly;
}
}  // namespace

Vec2 CameraCalibration::projectDistorted(const Vec3& p_cam) const {
  Vec2 n;
  switch (model) {
    case DistortionModel::None:
      n = Vec2(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z());
      break;
    case DistortionModel::RadTan:
      n = radtanDistort(distortion, Vec2(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z()));
      break;
    case DistortionModel::Equidistant: {
      const double rc = std::hypot(p_cam.x(), p_cam.y());
      if (rc < 1e-12 * std::abs(p_cam.z())) {
        n = Vec2(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z());
      } else {
        const double theta = std::atan2(rc, p_cam.z());
        const double td = equiThetaD(distortion, theta);
        n = Vec2(td * p_cam.x() / rc, td * p_cam.y() / rc);
      }
      break;
    }
    case DistortionModel::Fov: {
      const Vec2 u(p_cam.x() / p_cam.z(), p_cam.y() / p_cam.z());
      const double w = distortion[0];
      const double r = u.norm();
      const double fac = r < 1e-12 ? 1.0 : std::atan(r * 2.0 * std::tan(w / 2.0)) / (w * r);
      // fac -> 2 tan(w/2) / w as r -> 0.
      n = r < 1e-12 ? Vec2(u * (2.0 * std::tan(w / 2.0) / w)) : Vec2(u * fac);
      break;
    }
  }
  return {fx * n.x() + cx, fy * n.y() + cy};
}

Vec3 CameraCalibration::unprojectDistorted(const Vec2& uv) const {
  const Vec2 d((uv.x() - cx) / fx, (uv.y() - cy) / fy);
  switch (model) {
    case DistortionModel::None:
      return {d.x(), d.y(), 1.0};
    case DistortionModel::RadTan: {
      // Newton's method on radtanDistort(p) = d, starting at p = d.
      Vec2 p = d;
      for (int it = 0; it < 50; ++it) {
        Eigen::Matrix2d J;
        const Vec2 r = radtanDistort(distortion, p, &J) - d;
        if (r.squaredNorm() < 1e-30) break;
        const Vec2 step = J.partialPivLu().solve(r);
        if (!step.allFinite()) break;
        p -= step;
        if (step.squaredNorm() < 1e-32) break;
      }
      return {p.x(), p.y(), 1.0};
    }
    case DistortionModel::Equidistant: {
      const double td = d.norm();
      if (td < 1e-15) return {d.x(), d.y(), 1.0};
      double theta = td;
      for (int it = 0; it < 50; ++it) {
        double deriv = 0;
        const double f = equiThetaD(distortion, theta, &deriv) - td;
        if (std::abs(f) < 1e-15) break;
        if (deriv == 0 || !std::isfinite(deriv)) break;
        const double step = f / deriv;
        theta -= step;
        if (std::abs(step) < 1e-16) break;
      }
      const double r = std::tan(theta);
      return {d.x() / td * r, d.y() / td * r, 1.0};
    }
    case DistortionModel::Fov: {
      const double w = distortion[0];
      const double rd = d.norm();
      const double s = 2.0 * std::tan(w / 2.0);
      if (rd < 1e-15) return {d.x() * w / s, d.y() * w / s, 1.0};
      const double r = std::tan(rd * w) / s;
      return {d.x() / rd * r, d.y() / rd * r, 1.0};
    }
  }
  return {d.x(), d.y(), 1.0};
}

// ---------------------------------------------------------------------------------------------
// Undistorter

void UndistortOptions::check() const {
  requireOption(out_width >= 0 && out_height >= 0, "undistort.out_width/out_height", "must be >= 0");
  requireOption(out_width <= CameraCalibration::kMaxSide && out_height <= CameraCalibration::kMaxSide,
                "undistort.out_width/out_height", "must be <= " + std::to_string(CameraCalibration::kMaxSide));
  requireOption((out_width == 0) == (out_height == 0), "undistort.out_width/out_height",
                "set both or neither");
  requireOption(alpha >= 0 && alpha <= 1, "undistort.alpha", "must be in [0, 1]");
}

namespace {
// Unprojects a distorted pixel to the z = 1 plane, clamping rays that a pinhole cannot show.
Vec2 borderRay(const CameraCalibration& c, double u, double v) {
  constexpr double kMax = 10.0;  // ~84 degrees off axis
  const Vec2 dir((u - c.cx) / c.fx, (v - c.cy) / c.fy);
  const Vec3 r = c.unprojectDistorted(Vec2(u, v));
  // Rays at or beyond 90 degrees (fisheye) cannot be shown by a pinhole: clamp them.
  if (!r.allFinite() || r.head<2>().dot(dir) < 0 || r.head<2>().norm() > kMax) {
    const double n = dir.norm();
    return n > 0 ? Vec2(dir / n * kMax) : Vec2(0, 0);
  }
  return r.head<2>();
}

bool insideInput(const CameraCalibration& c, const Vec2& uv) {
  return uv.allFinite() && uv.x() >= 0 && uv.y() >= 0 && uv.x() <= c.width - 1 && uv.y() <= c.height - 1;
}
}  // namespace

Undistorter::Undistorter(const CameraCalibration& calib, const UndistortOptions& options) : in_(calib) {
  calib.check();
  options.check();
  const int W = options.out_width > 0 ? options.out_width : calib.width;
  const int H = options.out_height > 0 ? options.out_height : calib.height;
  out_.width = W;
  out_.height = H;

  const bool all_zero =
      std::all_of(calib.distortion.begin(), calib.distortion.end(), [](double d) { return d == 0; });
  const bool no_distortion = calib.model == DistortionModel::None ||
                             (calib.model == DistortionModel::RadTan && all_zero);
  if (no_distortion && W == calib.width && H == calib.height) {
    out_.fx = calib.fx;
    out_.fy = calib.fy;
    out_.cx = calib.cx;
    out_.cy = calib.cy;
    identity_ = true;
    return;
  }
  identity_ = false;
  if (W < 2 || H < 2)
    throw InputError(calib.source, "undistortion needs an image of at least 2x2 pixels, got " + std::to_string(W) +
                                       "x" + std::to_string(H));

  // Rectangle on the z = 1 plane: inner (every output pixel sees the input) and outer (every input
  // pixel is kept), from rays through densely sampled points of the input border.
  const int w = calib.width, h = calib.height;
  const int samples = 400;
  double in_xmin = -1e9, in_xmax = 1e9, in_ymin = -1e9, in_ymax = 1e9;
  double out_xmin = 1e9, out_xmax = -1e9, out_ymin = 1e9, out_ymax = -1e9;
  auto grow = [&](const Vec2& r) {
    out_xmin = std::min(out_xmin, r.x());
    out_xmax = std::max(out_xmax, r.x());
    out_ymin = std::min(out_ymin, r.y());
    out_ymax = std::max(out_ymax, r.y());
  };
  for (int i = 0; i <= samples; ++i) {
    const double t = static_cast<double>(i) / samples;
    const double u = t * (w - 1), v = t * (h - 1);
    const Vec2 left = borderRay(calib, 0, v), right = borderRay(calib, w - 1, v);
    const Vec2 top = borderRay(calib, u, 0), bottom = borderRay(calib, u, h - 1);
    in_xmin = std::max(in_xmin, left.x());
    in_xmax = std::min(in_xmax, right.x());
    in_ymin = std::max(in_ymin, top.y());
    in_ymax = std::min(in_ymax, bottom.y());
    grow(left), grow(right), grow(top), grow(bottom);
  }
  // The output K for a rectangle, shrunk (by 0.1% per side and step) until every output border
  // pixel of the crop samples inside the input image.
  const double a = options.alpha;
  auto setK = [&]() {
    const double xmin = in_xmin + a * (out_xmin - in_xmin), xmax = in_xmax + a * (out_xmax - in_xmax);
    const double ymin = in_ymin + a * (out_ymin - in_ymin), ymax = in_ymax + a * (out_ymax - in_ymax);
    out_.fx = (W - 1) / (xmax - xmin);
    out_.fy = (H - 1) / (ymax - ymin);
    out_.cx = -xmin * out_.fx;
    out_.cy = -ymin * out_.fy;
  };
  auto inside = [&](int u, int v) { return insideInput(calib, calib.projectDistorted(out_.unproject(Vec2(u, v)))); };
  for (int iter = 0;; ++iter) {
    setK();
    if (a > 0) break;  // with alpha > 0 black borders are wanted
    bool bad_l = false, bad_r = false, bad_t = false, bad_b = false;
    for (int v = 0; v < H; ++v) {
      bad_l = bad_l || !inside(0, v);
      bad_r = bad_r || !inside(W - 1, v);
    }
    for (int u = 0; u < W; ++u) {
      bad_t = bad_t || !inside(u, 0);
      bad_b = bad_b || !inside(u, H - 1);
    }
    if (!(bad_l || bad_r || bad_t || bad_b)) break;
    const double sx = 0.001 * (in_xmax - in_xmin), sy = 0.001 * (in_ymax - in_ymin);
    if (bad_l) in_xmin += sx;
    if (bad_r) in_xmax -= sx;
    if (bad_t) in_ymin += sy;
    if (bad_b) in_ymax -= sy;
    if (iter > 2000 || in_xmax <= in_xmin || in_ymax <= in_ymin)
      throw InputError(calib.source, "cannot find a valid undistorted image area (distortion too strong?)");
  }
  // A distortion that folds back (no inverse over the image) can leave the rectangle empty or
  // inverted, which would give a mirrored or infinite output camera.
  if (!(std::isfinite(out_.fx) && std::isfinite(out_.fy) && std::isfinite(out_.cx) && std::isfinite(out_.cy) &&
        out_.fx > 0 && out_.fy > 0))
    throw InputError(calib.source, "cannot find a valid undistorted image area (distortion too strong?)");

  map_x_.create(H, W, CV_32F);
  map_y_.create(H, W, CV_32F);
  for (int v = 0; v < H; ++v) {
    float* mx = map_x_.ptr<float>(v);
    float* my = map_y_.ptr<float>(v);
    for (int u = 0; u < W; ++u) {
      const Vec2 src = calib.projectDistorted(out_.unproject(Vec2(u, v)));
      if (src.allFinite()) {
        mx[u] = static_cast<float>(src.x());
        my[u] = static_cast<float>(src.y());
      } else {
        mx[u] = my[u] = -1e6f;  // outside: remap fills 0
      }
    }
  }
  // cv::remap with float maps and bilinear interpolation converts them to fixed point (1/32 px)
  // internally, tile by tile; converting once here gives the same result, faster.
  cv::Mat fixed_xy, fixed_a;
  cv::convertMaps(map_x_, map_y_, fixed_xy, fixed_a, CV_16SC2, false);
  map_x_ = fixed_xy;
  map_y_ = fixed_a;
}

cv::Mat Undistorter::undistort(const cv::Mat& distorted) const {
  if (distorted.empty()) throw InputError("undistort: empty image");
  if (distorted.channels() != 1 || (distorted.depth() != CV_8U && distorted.depth() != CV_32F))
    throw InputError("undistort: expected an 8-bit or float grey image");
  if (distorted.cols != in_.width || distorted.rows != in_.height)
    throw InputError("undistort: image is " + std::to_string(distorted.cols) + "x" + std::to_string(distorted.rows) +
                     ", calibration says " + std::to_string(in_.width) + "x" + std::to_string(in_.height));
  if (identity_) return distorted.clone();
  cv::Mat out;
  cv::remap(distorted, out, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return out;
}

}  // namespace dsmloop
