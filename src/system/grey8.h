#pragma once
// Private to src/system: the 8-bit image the corner detector and the initialiser's KLT need.
#include <opencv2/core.hpp>

namespace dsmloop {

/// The image itself when 8-bit, or a float (irradiance) image rounded and clipped to 0..255.
inline cv::Mat grey8(const cv::Mat& image) {
  if (image.type() == CV_8U) return image;
  cv::Mat m;
  image.convertTo(m, CV_8U);
  return m;
}

}  // namespace dsmloop
