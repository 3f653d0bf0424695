// ImagePyramid: level sizes, 2x2 averaging, central-difference gradients, bilinear lookup.
#include "dsmloop/image/pyramid.h"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

using namespace dsmloop;

TEST(Pyramid, LevelSizesHalveWithIntegerDivision) {
  const cv::Mat img(101, 150, CV_8U, cv::Scalar(7));
  const ImagePyramid pyr(img, 4);
  ASSERT_EQ(pyr.levels(), 4);
  const int w[] = {150, 75, 37, 18}, h[] = {101, 50, 25, 12};
  for (int l = 0; l < 4; ++l) {
    EXPECT_EQ(pyr.level(l).width, w[l]) << l;
    EXPECT_EQ(pyr.level(l).height, h[l]) << l;
    EXPECT_EQ(pyr.level(l).dI.size(), static_cast<size_t>(w[l] * h[l]));
    EXPECT_EQ(pyr.level(l).grad_sq.size(), static_cast<size_t>(w[l] * h[l]));
    EXPECT_FLOAT_EQ(pyr.level(l).intensity(w[l] / 2, h[l] / 2), 7.f);
  }
}

TEST(Pyramid, RejectsBadInput) {
  EXPECT_THROW(ImagePyramid(cv::Mat(), 2), std::invalid_argument);
  EXPECT_THROW(ImagePyramid(cv::Mat(8, 8, CV_8UC3), 2), std::invalid_argument);
  EXPECT_THROW(ImagePyramid(cv::Mat(8, 8, CV_8U), 0), std::invalid_argument);
}

TEST(Pyramid, NextLevelIsTheMeanOfTwoByTwoBlocks) {
  cv::Mat img(8, 10, CV_32F);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) img.at<float>(y, x) = static_cast<float>((x * 7 + y * 13) % 17) + 0.25f * x;
  const ImagePyramid pyr(img, 3);
  for (int l = 1; l < 3; ++l) {
    const PyramidLevel& P = pyr.level(l - 1);
    const PyramidLevel& L = pyr.level(l);
    for (int y = 0; y < L.height; ++y)
      for (int x = 0; x < L.width; ++x) {
        const float m = 0.25f * (P.intensity(2 * x, 2 * y) + P.intensity(2 * x + 1, 2 * y) +
                                 P.intensity(2 * x, 2 * y + 1) + P.intensity(2 * x + 1, 2 * y + 1));
        EXPECT_NEAR(L.intensity(x, y), m, 1e-5f) << l << " " << x << " " << y;
      }
  }
  // Level 0 is the image itself (8-bit input converted exactly).
  cv::Mat u8(4, 4, CV_8U);
  for (int i = 0; i < 16; ++i) u8.data[i] = static_cast<uchar>(i * 15);
  const ImagePyramid p8(u8, 2);
  for (int i = 0; i < 16; ++i) EXPECT_FLOAT_EQ(p8.level(0).intensity(i % 4, i / 4), static_cast<float>(i * 15));
  EXPECT_FLOAT_EQ(p8.level(1).intensity(0, 0), 0.25f * (0 + 15 + 60 + 75));
}

TEST(Pyramid, CentralDifferenceGradientsOnALinearRamp) {
  // I = 3 x + 2 y + 5: gx = 3, gy = 2 inside; 0 on the one-pixel border where the difference is undefined.
  cv::Mat img(20, 30, CV_32F);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) img.at<float>(y, x) = 3.f * x + 2.f * y + 5.f;
  const ImagePyramid pyr(img, 2);
  const PyramidLevel& L = pyr.level(0);
  for (int y = 0; y < L.height; ++y)
    for (int x = 0; x < L.width; ++x) {
      const Eigen::Vector3f& d = L.dI[static_cast<size_t>(y) * L.width + x];
      const float gx = (x > 0 && x < L.width - 1) ? 3.f : 0.f, gy = (y > 0 && y < L.height - 1) ? 2.f : 0.f;
      ASSERT_NEAR(d[0], 3.f * x + 2.f * y + 5.f, 1e-4f);
      ASSERT_NEAR(d[1], gx, 1e-4f) << x << " " << y;
      ASSERT_NEAR(d[2], gy, 1e-4f) << x << " " << y;
      ASSERT_NEAR(L.grad_sq[static_cast<size_t>(y) * L.width + x], gx * gx + gy * gy, 1e-3f);
    }
  // Level 1 of the ramp is a ramp with twice the slope per (coarse) pixel.
  const PyramidLevel& L1 = pyr.level(1);
  for (int y = 1; y < L1.height - 1; ++y)
    for (int x = 1; x < L1.width - 1; ++x) {
      const Eigen::Vector3f& d = L1.dI[static_cast<size_t>(y) * L1.width + x];
      ASSERT_NEAR(d[1], 6.f, 1e-4f);
      ASSERT_NEAR(d[2], 4.f, 1e-4f);
      ASSERT_NEAR(d[0], 3.f * (2 * x + 0.5f) + 2.f * (2 * y + 0.5f) + 5.f, 1e-4f);
    }
}

TEST(Pyramid, InterpolationIsExactOnABilinearFunction) {
  // f = 2 + 0.5 x - 1.5 y + 0.25 x y is reproduced exactly by bilinear interpolation of its samples,
  // and so are its (central-difference) derivatives, which are bilinear too inside the border.
  auto f = [](double x, double y) { return 2.0 + 0.5 * x - 1.5 * y + 0.25 * x * y; };
  cv::Mat img(16, 20, CV_32F);
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) img.at<float>(y, x) = static_cast<float>(f(x, y));
  const ImagePyramid pyr(img, 1);
  const PyramidLevel& L = pyr.level(0);
  for (double y = 1.0; y < L.height - 2; y += 0.37)
    for (double x = 1.0; x < L.width - 2; x += 0.29) {
      const Eigen::Vector3f d = interpolateDI(L.data(), static_cast<float>(x), static_cast<float>(y), L.width);
      ASSERT_NEAR(d[0], f(x, y), 2e-4) << x << " " << y;
      ASSERT_NEAR(d[1], 0.5 + 0.25 * y, 2e-4) << x << " " << y;   // df/dx
      ASSERT_NEAR(d[2], -1.5 + 0.25 * x, 2e-4) << x << " " << y;  // df/dy
      ASSERT_NEAR(interpolateI(L.data(), static_cast<float>(x), static_cast<float>(y), L.width), f(x, y), 2e-4);
    }
  // At integer positions the lookup returns the stored sample.
  const Eigen::Vector3f d = interpolateDI(L.data(), 5.f, 7.f, L.width);
  EXPECT_FLOAT_EQ(d[0], L.intensity(5, 7));
}
