#pragma once
// Shared by the frontend and mapping tests: one pinhole "room" synthesizer per process, renders
// at poses relative to a base pose, and the true inverse depth from the rendered depth map.
#include <cmath>
#include <memory>

#include <opencv2/core.hpp>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/synth/synth.h"

namespace odo_test {

using dsmloop::SE3;
using dsmloop::Vec3;

/// Room scene, ideal pinhole camera (no distortion), small textures so that it builds quickly.
inline const dsmloop::synth::Synthesizer& synth() {
  static const std::unique_ptr<dsmloop::synth::Synthesizer> s = [] {
    dsmloop::synth::SynthOptions o;
    o.scene.name = "room";
    o.scene.texture_size = 256;
    o.scene.texel_m = 0.01;
    o.trajectory.name = "circle";
    o.camera.distortion = {};
    o.frames = 5;
    return std::make_unique<dsmloop::synth::Synthesizer>(o);
  }();
  return *s;
}

inline dsmloop::PinholeCamera camera() { return synth().camera().pinhole(); }

/// Camera-to-world base pose of the tests (the trajectory's first frame).
inline SE3 basePose() { return synth().pose(0); }

/// Small rigid motion in the camera frame: translation (m) and rotation vector (rad).
inline SE3 motion(double tx, double ty, double tz, double wx = 0, double wy = 0, double wz = 0) {
  dsmloop::Vec6 xi;
  xi << 0, 0, 0, wx, wy, wz;
  SE3 R = SE3::exp(xi);
  R.translation() = Vec3(tx, ty, tz);
  return R;
}

/// Inverse depth at an integer pixel of a rendered depth map (0 when no surface or on a depth edge).
inline float trueIdepth(const cv::Mat& depth, int x, int y) {
  const float z = depth.at<float>(y, x);
  if (!(z > 0.f)) return 0.f;
  // Reject depth discontinuities: a point there has no single true depth.
  for (int dy = -2; dy <= 2; ++dy)
    for (int dx = -2; dx <= 2; ++dx) {
      const int xx = x + dx, yy = y + dy;
      if (xx < 0 || yy < 0 || xx >= depth.cols || yy >= depth.rows) return 0.f;
      const float zz = depth.at<float>(yy, xx);
      if (!(zz > 0.f) || std::abs(zz - z) > 0.05f * z) return 0.f;
    }
  return 1.f / z;
}

}  // namespace odo_test
