#include "dsmloop/image/pyramid.h"

#include <stdexcept>

namespace dsmloop {

ImagePyramid::ImagePyramid(const cv::Mat& image, int levels) {
  if (image.empty() || image.channels() != 1) throw std::invalid_argument("ImagePyramid: need a grey image");
  if (levels < 1) throw std::invalid_argument("ImagePyramid: levels must be >= 1");
  cv::Mat f;
  if (image.type() == CV_32F) f = image;
  else image.convertTo(f, CV_32F);

  levels_.resize(static_cast<size_t>(levels));
  std::vector<float> cur(f.total());
  for (int y = 0; y < f.rows; ++y) {
    const float* row = f.ptr<float>(y);
    std::copy(row, row + f.cols, cur.begin() + static_cast<long>(y) * f.cols);
  }
  int w = f.cols, h = f.rows;
  for (int l = 0; l < levels; ++l) {
    PyramidLevel& L = levels_[static_cast<size_t>(l)];
    L.width = w;
    L.height = h;
    L.dI.assign(static_cast<size_t>(w) * h, Eigen::Vector3f::Zero());
    L.grad_sq.assign(static_cast<size_t>(w) * h, 0.f);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const size_t i = static_cast<size_t>(y) * w + x;
        float gx = 0.f, gy = 0.f;
        if (x > 0 && x < w - 1) gx = 0.5f * (cur[i + 1] - cur[i - 1]);
        if (y > 0 && y < h - 1) gy = 0.5f * (cur[i + w] - cur[i - w]);
        L.dI[i] = Eigen::Vector3f(cur[i], gx, gy);
        L.grad_sq[i] = gx * gx + gy * gy;
      }
    }
    if (l + 1 < levels) {
      const int w2 = w / 2, h2 = h / 2;
      std::vector<float> next(static_cast<size_t>(w2) * h2);
      for (int y = 0; y < h2; ++y)
        for (int x = 0; x < w2; ++x) {
          const size_t i = static_cast<size_t>(2 * y) * w + 2 * x;
          next[static_cast<size_t>(y) * w2 + x] = 0.25f * (cur[i] + cur[i + 1] + cur[i + w] + cur[i + w + 1]);
        }
      cur.swap(next);
      w = w2;
      h = h2;
    }
  }
}

}  // namespace dsmloop
