// CompactImage: lossless (the same pixels back), smaller than the raw image on a camera-like
// image, float images kept as they are.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "dsmloop/image/compact_image.h"

namespace {

cv::Mat cameraLikeImage(int w, int h, unsigned seed) {
  // Smooth structure plus sensor noise (sigma 1.5 grey levels), as the rendered suites have.
  cv::Mat img(h, w, CV_8UC1);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 1.5);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double v = 128 + 60 * std::sin(x * 0.05) * std::cos(y * 0.07) + 30 * ((x / 40 + y / 30) % 2) + noise(rng);
      img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(v);
    }
  return img;
}

TEST(CompactImage, GivesBackExactlyThePixelsAndIsSmaller) {
  const cv::Mat img = cameraLikeImage(640, 480, 3);
  const auto c = dsmloop::CompactImage::encode(img);
  const cv::Mat back = c->decode();
  ASSERT_EQ(back.type(), CV_8UC1);
  ASSERT_EQ(back.size(), img.size());
  EXPECT_EQ(cv::countNonZero(back != img), 0);
  EXPECT_LT(c->bytes(), img.total() * 3 / 4);  // noisy: about half; flat images far less
  EXPECT_EQ(c->width(), 640);
  EXPECT_EQ(c->height(), 480);
}

TEST(CompactImage, KeepsFloatImagesAsTheyAre) {
  cv::Mat f(48, 64, CV_32FC1);
  cv::randu(f, 0.0f, 255.0f);
  const auto c = dsmloop::CompactImage::encode(f);
  const cv::Mat back = c->decode();
  ASSERT_EQ(back.type(), CV_32FC1);
  EXPECT_EQ(cv::countNonZero(back != f), 0);
  EXPECT_EQ(c->bytes(), f.total() * sizeof(float));
}

TEST(CompactImage, RefusesAnEmptyImage) { EXPECT_THROW(dsmloop::CompactImage::encode(cv::Mat()), std::invalid_argument); }

}  // namespace
