#pragma once
// Synthetic images and descriptors for the place tests.
#include <cstdint>
#include <random>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "dsmloop/place/corners.h"

namespace dsmloop::test {

/// A textured random scene: blurred noise plus random filled rectangles, circles and lines.
inline cv::Mat randomScene(uint64_t seed, int w = 640, int h = 480) {
  std::mt19937_64 rng(seed);
  cv::Mat img(h, w, CV_8UC1);
  cv::Mat noise(h / 8, w / 8, CV_8UC1);
  for (int y = 0; y < noise.rows; ++y)
    for (int x = 0; x < noise.cols; ++x) noise.at<uint8_t>(y, x) = static_cast<uint8_t>(rng() % 256);
  cv::resize(noise, img, img.size(), 0, 0, cv::INTER_CUBIC);
  for (int i = 0; i < 60; ++i) {
    const int x = static_cast<int>(rng() % w), y = static_cast<int>(rng() % h);
    const int s = 8 + static_cast<int>(rng() % 50);
    const int c = static_cast<int>(rng() % 256);
    switch (rng() % 3) {
      case 0: cv::rectangle(img, cv::Rect(x, y, s, s * (1 + static_cast<int>(rng() % 2))), cv::Scalar(c), cv::FILLED); break;
      case 1: cv::circle(img, cv::Point(x, y), s / 2, cv::Scalar(c), cv::FILLED); break;
      default: cv::line(img, cv::Point(x, y), cv::Point(x + s, y + static_cast<int>(rng() % 40) - 20), cv::Scalar(c), 3); break;
    }
  }
  return img;
}

/// `img` shifted by (dx, dy) pixels with additive Gaussian noise of `sigma` grey levels.
inline cv::Mat perturb(const cv::Mat& img, double dx, double dy, double sigma, uint64_t seed) {
  cv::Mat M = (cv::Mat_<double>(2, 3) << 1, 0, dx, 0, 1, dy);
  cv::Mat out;
  cv::warpAffine(img, out, M, img.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
  cv::Mat n(img.size(), CV_16SC1);
  cv::theRNG().state = seed;
  cv::randn(n, 0, sigma);
  cv::Mat o16;
  out.convertTo(o16, CV_16SC1);
  o16 += n;
  o16.convertTo(out, CV_8UC1);
  return out;
}

/// Descriptors drawn around `clusters` random centres with `flips` random bit flips each.
inline std::vector<std::vector<OrbDescriptor>> clusteredDescriptors(uint64_t seed, int clusters,
                                                                     int images, int per_image,
                                                                     int flips) {
  std::mt19937_64 rng(seed);
  std::vector<OrbDescriptor> centres(static_cast<size_t>(clusters));
  for (auto& c : centres) for (auto& w : c) w = rng();
  std::vector<std::vector<OrbDescriptor>> out(static_cast<size_t>(images));
  for (auto& im : out) {
    for (int i = 0; i < per_image; ++i) {
      OrbDescriptor d = centres[rng() % centres.size()];
      for (int f = 0; f < flips; ++f) {
        const int b = static_cast<int>(rng() % 256);
        d[static_cast<size_t>(b / 64)] ^= 1ull << (b % 64);
      }
      im.push_back(d);
    }
  }
  return out;
}

}  // namespace dsmloop::test
