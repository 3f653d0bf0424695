#pragma once
// Image pyramid of a grey float image: per level intensity and central-difference gradients,
// stored interleaved (I, dI/dx, dI/dy) for one bilinear lookup of all three.
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

namespace dsmloop {

struct PyramidLevel {
  int width = 0, height = 0;
  std::vector<Eigen::Vector3f> dI;  ///< (I, gx, gy) per pixel, row-major
  std::vector<float> grad_sq;       ///< gx^2 + gy^2 per pixel

  const Eigen::Vector3f* data() const { return dI.data(); }
  float intensity(int x, int y) const { return dI[static_cast<size_t>(y) * width + x][0]; }
};

class ImagePyramid {
 public:
  ImagePyramid() = default;
  /// Builds `levels` levels from a CV_8U or CV_32F single-channel image (level 0 = full size).
  ImagePyramid(const cv::Mat& image, int levels);
  int levels() const { return static_cast<int>(levels_.size()); }
  const PyramidLevel& level(int l) const { return levels_[static_cast<size_t>(l)]; }
  /// Bytes held by all levels.
  size_t bytes() const {
    size_t n = 0;
    for (const PyramidLevel& l : levels_) n += l.dI.capacity() * sizeof(Eigen::Vector3f) + l.grad_sq.capacity() * sizeof(float);
    return n;
  }

 private:
  std::vector<PyramidLevel> levels_;
};

/// Bilinear interpolation of (I, gx, gy) at (x, y); the caller guarantees 0 <= x < w-1, 0 <= y < h-1.
[[gnu::always_inline]] inline Eigen::Vector3f interpolateDI(const Eigen::Vector3f* img, float x, float y, int width) {
  const int ix = static_cast<int>(x), iy = static_cast<int>(y);
  const float dx = x - static_cast<float>(ix), dy = y - static_cast<float>(iy);
  // Plain scalar arithmetic: GCC does not inline Eigen's expression loop for this at -O2, and
  // this is the innermost operation of tracking, tracing and the BA.
  const float w00 = (1.f - dx) * (1.f - dy), w10 = dx * (1.f - dy), w01 = (1.f - dx) * dy, w11 = dx * dy;
  const float* p = img[static_cast<size_t>(iy) * width + ix].data();
  const float* q = p + 3 * static_cast<size_t>(width);
  return Eigen::Vector3f(w00 * p[0] + w10 * p[3] + w01 * q[0] + w11 * q[3],
                         w00 * p[1] + w10 * p[4] + w01 * q[1] + w11 * q[4],
                         w00 * p[2] + w10 * p[5] + w01 * q[2] + w11 * q[5]);
}

/// Bilinear interpolation of the intensity only.
[[gnu::always_inline]] inline float interpolateI(const Eigen::Vector3f* img, float x, float y, int width) {
  const int ix = static_cast<int>(x), iy = static_cast<int>(y);
  const float dx = x - static_cast<float>(ix), dy = y - static_cast<float>(iy);
  const Eigen::Vector3f* p = img + static_cast<size_t>(iy) * width + ix;
  return (1.f - dy) * ((1.f - dx) * p[0][0] + dx * p[1][0]) + dy * ((1.f - dx) * p[width][0] + dx * p[width + 1][0]);
}

/// DSO's 8-pixel residual pattern (offsets in pixels around the point).
inline constexpr int kPatternSize = 8;
inline constexpr int kPattern[kPatternSize][2] = {{0, -2}, {-1, -1}, {1, -1}, {-2, 0},
                                                  {0, 0},  {2, 0},   {-1, 1}, {0, 2}};

}  // namespace dsmloop
