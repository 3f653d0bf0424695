#pragma once
// A keyframe image kept compressed while nothing needs its pixels (a keyframe outside the
// window and not reused for a while): lossless, so decode() gives back exactly the pixels that
// went in and results do not depend on when a keyframe was compressed or woken again.
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

namespace dsmloop {

class CompactImage {
 public:
  /// 8-bit single-channel images are stored as PNG (fast setting: Huffman coding of the
  /// filtered rows, about half the raw size on camera images with noise, 5-10 ms for 1241x376);
  /// float images on the irradiance grid (every pixel k / kIrradianceSteps, k in 0..65535, as
  /// the frame stream delivers calibrated images) as a 16-bit PNG of k (about 4x smaller than
  /// the floats, 2x the 8-bit PNG); other images are kept as they are. Throws
  /// std::invalid_argument on an empty image.
  static std::shared_ptr<const CompactImage> encode(const cv::Mat& image);

  /// The image, exactly as given to encode() (a new buffer for PNG: CV_8UC1 from an 8-bit PNG,
  /// CV_32FC1 from a 16-bit one; the kept Mat otherwise).
  cv::Mat decode() const;
  /// Bytes held (the encoded stream, or the raw image).
  size_t bytes() const { return raw_.empty() ? png_.size() : raw_.total() * raw_.elemSize(); }
  /// The stored form (map files): the PNG stream of an 8-bit or grid float image (empty
  /// otherwise) and the raw image of any other (empty for PNG).
  const std::vector<uint8_t>& png() const { return png_; }
  const cv::Mat& raw() const { return raw_; }
  /// From a stored PNG stream (8-bit, or 16-bit for a grid float image) of a width x height
  /// image (map files); decode() checks it.
  static std::shared_ptr<const CompactImage> fromPng(std::vector<uint8_t> png, int width, int height);
  /// From a raw image of another type, kept as it is.
  static std::shared_ptr<const CompactImage> fromRaw(const cv::Mat& raw);
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  std::vector<uint8_t> png_;
  cv::Mat raw_;
  int width_ = 0, height_ = 0;
};

}  // namespace dsmloop
