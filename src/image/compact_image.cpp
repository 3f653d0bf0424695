#include "dsmloop/image/compact_image.h"

#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <vector>

#include "dsmloop/io/photometric.h"

namespace dsmloop {

std::shared_ptr<const CompactImage> CompactImage::encode(const cv::Mat& image) {
  if (image.empty()) throw std::invalid_argument("CompactImage::encode: empty image");
  auto c = std::make_shared<CompactImage>();
  c->width_ = image.cols;
  c->height_ = image.rows;
  if (image.type() == CV_8UC1) {
    // Level 1 with Huffman-only coding: as small as the slow settings on noisy images, 3-5x faster.
    const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY};
    if (cv::imencode(".png", image, c->png_, params)) {
      c->png_.shrink_to_fit();
      return c;
    }
    c->png_.clear();
  } else if (image.type() == CV_32FC1) {
    // On the irradiance grid: k / steps exactly, k a 16-bit integer. Checked pixel by pixel
    // (round trip), so anything else (off the grid, negative, too large, NaN) stays raw.
    const cv::Mat k = irradianceToSteps(image), back = stepsToIrradiance(k);
    cv::Mat differs;
    cv::compare(back, image, differs, cv::CMP_NE);
    const std::vector<int> params = {cv::IMWRITE_PNG_COMPRESSION, 1, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY};
    // checkRange refuses NaN and infinities (OpenCV's compare does not flag a NaN against 0).
    if (cv::checkRange(image, true, nullptr, 0.0, 65536.0 / kIrradianceSteps) && cv::countNonZero(differs) == 0 &&
        cv::imencode(".png", k, c->png_, params)) {
      c->png_.shrink_to_fit();
      return c;
    }
    c->png_.clear();
  }
  c->raw_ = image.clone();
  return c;
}

std::shared_ptr<const CompactImage> CompactImage::fromPng(std::vector<uint8_t> png, int width, int height) {
  auto c = std::make_shared<CompactImage>();
  c->png_ = std::move(png);
  c->width_ = width;
  c->height_ = height;
  return c;
}

std::shared_ptr<const CompactImage> CompactImage::fromRaw(const cv::Mat& raw) {
  if (raw.empty()) throw std::invalid_argument("CompactImage::fromRaw: empty image");
  auto c = std::make_shared<CompactImage>();
  c->raw_ = raw.clone();
  c->width_ = raw.cols;
  c->height_ = raw.rows;
  return c;
}

cv::Mat CompactImage::decode() const {
  if (!raw_.empty()) return raw_;
  cv::Mat out = cv::imdecode(png_, cv::IMREAD_UNCHANGED);
  if (out.empty() || out.cols != width_ || out.rows != height_ || (out.type() != CV_8UC1 && out.type() != CV_16UC1))
    throw std::runtime_error("CompactImage::decode: the stored image does not decode");
  return out.type() == CV_16UC1 ? stepsToIrradiance(out) : out;
}

}  // namespace dsmloop
