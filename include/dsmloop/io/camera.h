#pragma once
// Camera models and undistortion. Every input camera (pinhole + radial-tangential, equidistant
// fisheye, FOV/ATAN) is undistorted once, through a precomputed remap, into a pinhole output camera.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "dsmloop/geometry/se3.h"

namespace dsmloop {

using Vec2 = Eigen::Vector2d;

enum class DistortionModel { None, RadTan, Equidistant, Fov };
DistortionModel parseDistortionModel(const std::string& name);  // throws InputError
std::string toString(DistortionModel m);

/// An ideal pinhole camera (the output of undistortion; all tracking uses this one).
struct PinholeCamera {
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;

  Vec2 project(const Vec3& p_cam) const { return {fx * p_cam.x() / p_cam.z() + cx, fy * p_cam.y() / p_cam.z() + cy}; }
  /// Ray with z = 1 through pixel (u, v).
  Vec3 unproject(const Vec2& uv) const { return {(uv.x() - cx) / fx, (uv.y() - cy) / fy, 1.0}; }
  bool inImage(const Vec2& uv, double border = 0) const {
    return uv.x() >= border && uv.y() >= border && uv.x() <= width - 1 - border && uv.y() <= height - 1 - border;
  }
  /// The same camera at pyramid level `level` (image size halved per level, pixel centres kept).
  PinholeCamera scaled(int level) const;
  /// The same camera with fx and fy multiplied by `factor` (principal point and size kept): a
  /// focal length refined by self-calibration.
  PinholeCamera withFocalScale(double factor) const {
    PinholeCamera c = *this;
    c.fx *= factor;
    c.fy *= factor;
    return c;
  }
  Eigen::Matrix3d K() const;
};

/// The calibration of an input camera as read from a dataset.
struct CameraCalibration {
  static constexpr int kMaxSide = 32768;  ///< largest image side a calibration may give
  int width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  DistortionModel model = DistortionModel::None;
  /// RadTan: k1 k2 p1 p2 [k3]; Equidistant: k1 k2 k3 k4; Fov: w.
  std::vector<double> distortion;
  SE3 T_body_cam;       ///< camera in the body (IMU/ground-truth) frame, EuRoC's T_BS
  double rate_hz = 0;   ///< 0 when unknown
  std::string source;   ///< file it came from, for error messages

  /// Throws InputError naming `source` when a value is missing, NaN, or out of range.
  void check() const;
  /// Maps a point in the camera frame to distorted pixel coordinates.
  Vec2 projectDistorted(const Vec3& p_cam) const;
  /// Inverse of projectDistorted: ray (z = 1) through a distorted pixel (iterative).
  Vec3 unprojectDistorted(const Vec2& uv) const;
};

/// Reads a calibration YAML: either EuRoC's sensor.yaml keys (resolution, intrinsics,
/// distortion_model, distortion_coefficients, T_BS, rate_hz) or the same keys with the
/// camera_model set to pinhole/fisheye/fov. Throws InputError naming the file.
CameraCalibration readCalibrationYaml(const std::string& path);

/// Reads an already parsed calibration YAML text (the `%YAML:1.0` line, if any, removed or not);
/// `source` names it in error messages.
CameraCalibration parseCalibrationYaml(const std::string& text, const std::string& source);

struct UndistortOptions {
  int out_width = 0;   ///< 0: same as the input
  int out_height = 0;
  /// 0: keep only valid pixels (crop), 1: keep all input pixels (black borders); as OpenCV's alpha.
  double alpha = 0.0;

  template <class V>
  void visit(V& v) { v("out_width", out_width); v("out_height", out_height); v("alpha", alpha); }
  void check() const;
};

/// A camera.txt as DSO / TUM monoVO write it: line 1 the model ("fx fy cx cy w" = FOV,
/// "fx fy cx cy 0" = pinhole, 8 numbers = RadTan, or prefixed "FOV|Pinhole|RadTan|EquiDistant|
/// KannalaBrandt ..."; intrinsics below 1 are relative to the image size), line 2 "width height",
/// line 3 "crop|full|none" or a relative output K "fx fy cx cy 0", line 4 "out_width out_height".
struct DsoCameraFile {
  CameraCalibration calib;
  UndistortOptions undistort;  ///< output size (line 4) and alpha (crop 0 / full 1)
};
DsoCameraFile readDsoCameraTxt(const std::string& path);
/// The same for the text of a camera.txt; `source` names it in error messages.
DsoCameraFile parseDsoCameraTxt(const std::string& text, const std::string& source);

/// The projection matrix `key` ("P0".."P3") of a KITTI odometry calib.txt text ("P0: " and 12
/// numbers a line), row-major 3x4. Throws InputError naming `source` when it is missing or bad.
std::vector<double> parseKittiProjection(const std::string& text, const std::string& key, const std::string& source);

/// Precomputes the remap once; undistort() is then one cv::remap per image.
class Undistorter {
 public:
  Undistorter() = default;
  Undistorter(const CameraCalibration& calib, const UndistortOptions& options = {});
  const PinholeCamera& output() const { return out_; }
  /// Undistorts an 8-bit or float grey image of the input size. Returns the same type.
  cv::Mat undistort(const cv::Mat& distorted) const;
  bool isIdentity() const { return identity_; }
  const CameraCalibration& input() const { return in_; }
  /// Distorted input pixel that output pixel (u, v) samples (what the remap uses).
  Vec2 sourcePixel(const Vec2& uv_out) const { return in_.projectDistorted(out_.unproject(uv_out)); }

 private:
  CameraCalibration in_;
  PinholeCamera out_;
  cv::Mat map_x_, map_y_;
  bool identity_ = true;
};

}  // namespace dsmloop
