// CompactImage: lossless (the same pixels back), smaller than the raw image on a camera-like
// image, float irradiance on the 1/4 grey-level grid as a 16-bit PNG, other floats as they are.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <cmath>
#include <random>

#include "dsmloop/image/compact_image.h"
#include "dsmloop/io/photometric.h"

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

TEST(CompactImage, GridIrradianceIsA16BitPngWithExactlyThePixels) {
  // A calibrated camera image: gamma 1.8 expanded, divided by a vignette, rounded to the grid
  // as the frame stream delivers it.
  const cv::Mat img = cameraLikeImage(640, 480, 5);
  cv::Mat f(img.size(), CV_32FC1);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const double r2 = (std::pow(x - 320.0, 2) + std::pow(y - 240.0, 2)) / (400.0 * 400.0);
      f.at<float>(y, x) = static_cast<float>(255.0 * std::pow(img.at<uint8_t>(y, x) / 255.0, 1.8) / (1.0 - 0.35 * r2));
    }
  const cv::Mat q = dsmloop::quantiseIrradiance(f);
  const auto c = dsmloop::CompactImage::encode(q);
  EXPECT_FALSE(c->png().empty());
  EXPECT_TRUE(c->raw().empty());
  const cv::Mat back = c->decode();
  ASSERT_EQ(back.type(), CV_32FC1);
  ASSERT_EQ(back.size(), q.size());
  EXPECT_EQ(cv::countNonZero(back != q), 0);
  EXPECT_LT(c->bytes() * 2, q.total() * sizeof(float));  // 4 bytes a pixel raw
  // The same stream read back as a map file holds it.
  const auto again = dsmloop::CompactImage::fromPng(c->png(), 640, 480);
  EXPECT_EQ(cv::countNonZero(again->decode() != q), 0);
}

TEST(CompactImage, QuantisedIrradianceIsOnTheGridAndClamped) {
  cv::Mat f = (cv::Mat_<float>(1, 5) << -3.0f, 0.06f, 10.07f, 255.0f, 1e6f);
  const cv::Mat q = dsmloop::quantiseIrradiance(f);
  EXPECT_EQ(q.at<float>(0, 0), 0.0f);
  EXPECT_EQ(q.at<float>(0, 1), 0.0f);    // 0.24 steps
  EXPECT_EQ(q.at<float>(0, 2), 10.0f);   // 40.28 steps -> 40
  EXPECT_EQ(dsmloop::quantiseIrradiance(cv::Mat_<float>(1, 1, 10.2f)).at<float>(0, 0), 10.25f);  // 40.8 -> 41
  EXPECT_EQ(q.at<float>(0, 3), 255.0f);
  EXPECT_EQ(q.at<float>(0, 4), 65535.0f / dsmloop::kIrradianceSteps);
}

TEST(CompactImage, KeepsOffGridFloatImagesAsTheyAre) {
  cv::Mat f(48, 64, CV_32FC1);
  cv::randu(f, 0.0f, 255.0f);
  const auto c = dsmloop::CompactImage::encode(f);
  const cv::Mat back = c->decode();
  ASSERT_EQ(back.type(), CV_32FC1);
  EXPECT_EQ(cv::countNonZero(back != f), 0);
  EXPECT_EQ(c->bytes(), f.total() * sizeof(float));
  EXPECT_TRUE(c->png().empty());
  // NaN and negative values are off the grid too.
  cv::Mat g = dsmloop::quantiseIrradiance(f);
  g.at<float>(3, 4) = std::nanf("");
  EXPECT_TRUE(dsmloop::CompactImage::encode(g)->png().empty());
  g.at<float>(3, 4) = -0.125f;
  EXPECT_TRUE(dsmloop::CompactImage::encode(g)->png().empty());
}

TEST(CompactImage, RefusesAnEmptyImage) { EXPECT_THROW(dsmloop::CompactImage::encode(cv::Mat()), std::invalid_argument); }

}  // namespace
