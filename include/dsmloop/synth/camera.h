#pragma once
// The virtual camera of the synthetic renderer: pinhole intrinsics with optional
// radial-tangential distortion (EuRoC/OpenCV convention, pixel centres at integer coordinates),
// and the per-pixel ray table the renderer casts (each distorted pixel along its exact ray).
#include <cstdint>
#include <string>
#include <vector>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/io/camera.h"

namespace dsmloop::synth {

/// Camera of the rendered sequence. Defaults: EuRoC MAV cam0 (752x480, 20 Hz, radtan).
struct SynthCameraOptions {
  int width = 752;
  int height = 480;
  double fx = 458.654, fy = 457.296, cx = 367.215, cy = 248.375;
  double rate_hz = 20.0;
  /// Radial-tangential k1 k2 p1 p2 [k3]; empty = ideal pinhole (no distortion).
  std::vector<double> distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};

  template <class V>
  void visit(V& v) {
    v("width", width); v("height", height); v("fx", fx); v("fy", fy); v("cx", cx); v("cy", cy);
    v("rate_hz", rate_hz); v("distortion", distortion);
  }
  void check() const;
};

class SynthCamera {
 public:
  /// Builds the ray table (one Newton inversion of the distortion per pixel). Calls check().
  explicit SynthCamera(const SynthCameraOptions& options = {});

  const SynthCameraOptions& options() const { return opt_; }
  int width() const { return opt_.width; }
  int height() const { return opt_.height; }

  /// Distorted pixel coordinates of a point in the camera frame (z > 0).
  Vec2 projectDistorted(const Vec3& p_cam) const;
  /// Ray (z = 1) through a distorted pixel; throws std::runtime_error if the inversion fails.
  Vec3 unprojectDistorted(const Vec2& uv) const;
  /// Normalised coordinates -> distorted normalised coordinates.
  Vec2 distort(const Vec2& xy) const;

  /// Unit ray of pixel (x, y) in the camera frame (x right, y down, z forward).
  const float* ray(int x, int y) const { return &rays_[3 * (static_cast<size_t>(y) * opt_.width + x)]; }
  /// Angle (radians) subtended by pixel (x, y): the ray footprint used for mip-mapping.
  float pixelAngle(int x, int y) const { return pixel_angle_[static_cast<size_t>(y) * opt_.width + x]; }

  /// The calibration as the dataset readers see it (T_body_cam identity, EuRoC sensor.yaml keys).
  CameraCalibration calibration() const;
  /// The same camera without distortion (for images rendered with an ideal pinhole model).
  PinholeCamera pinhole() const;

 private:
  SynthCameraOptions opt_;
  std::vector<float> rays_;
  std::vector<float> pixel_angle_;
};

}  // namespace dsmloop::synth
