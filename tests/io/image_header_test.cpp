#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <cstring>
#include <string>
#include <vector>

#include "dsmloop/io/image_header.h"

namespace dsmloop {
namespace {

std::vector<uint8_t> encode(const std::string& ext, const cv::Mat& m) {
  std::vector<uint8_t> b;
  EXPECT_TRUE(cv::imencode(ext, m, b)) << ext;
  return b;
}

TEST(ImageHeader, SizeOfEveryFrameFormatAsOpenCvWritesIt) {
  for (const int channels : {1, 3}) {
    const cv::Mat m(23, 37, channels == 1 ? CV_8UC1 : CV_8UC3, cv::Scalar::all(90));
    for (const char* ext : {".png", ".jpg", ".pgm", ".ppm", ".bmp", ".tiff"}) {
      if ((channels == 3 && std::string(ext) == ".pgm") || (channels == 1 && std::string(ext) == ".ppm")) continue;
      ImageHeader h;
      std::string problem;
      ASSERT_TRUE(readImageHeader(encode(ext, m), h, problem)) << ext << ": " << problem;
      EXPECT_EQ(h.width, 37) << ext;
      EXPECT_EQ(h.height, 23) << ext;
    }
  }
  const cv::Mat deep(23, 37, CV_16U, cv::Scalar(4000));
  ImageHeader h;
  std::string problem;
  ASSERT_TRUE(readImageHeader(encode(".png", deep), h, problem)) << problem;
  EXPECT_EQ(h.format, "PNG");
  EXPECT_EQ(h.width, 37);
}

TEST(ImageHeader, OtherFormatsAndBrokenHeadersAreRefused) {
  auto refused = [](const std::vector<uint8_t>& b) {
    ImageHeader h;
    std::string problem;
    return readImageHeader(b, h, problem) ? std::string() : problem;
  };
  const cv::Mat hdr(12, 16, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5));
  EXPECT_NE(refused(encode(".hdr", hdr)).find("supported format"), std::string::npos);
  EXPECT_NE(refused({}).find("supported format"), std::string::npos);
  const std::vector<uint8_t> png = encode(".png", cv::Mat(12, 16, CV_8UC1, cv::Scalar(3)));
  EXPECT_NE(refused(std::vector<uint8_t>(png.begin(), png.begin() + 14)).find("PNG"), std::string::npos);
  std::vector<uint8_t> zero = png;
  std::memset(zero.data() + 16, 0, 4);  // width 0
  EXPECT_NE(refused(zero).find("image size 0x12"), std::string::npos);
  const std::vector<uint8_t> jpg = encode(".jpg", cv::Mat(12, 16, CV_8UC1, cv::Scalar(3)));
  EXPECT_NE(refused(std::vector<uint8_t>(jpg.begin(), jpg.begin() + 20)).find("JPEG"), std::string::npos);
  EXPECT_NE(refused({'P', '5', '\n', '#', ' ', 'x', '\n'}).find("PNM"), std::string::npos);
  EXPECT_NE(refused({'B', 'M', 0, 0}).find("BMP"), std::string::npos);
  // Found by fuzzing (fuzz/corpus/image/regression-tiff-huge-strip): a 12-row TIFF 19778 pixels wide
  // claiming 18761 rows per strip, for which OpenCV allocated 1.5 GB.
  std::vector<uint8_t> tiff = {'I', 'I', 0x2a, 0, 8, 0, 0, 0, 3, 0};
  auto entry = [&](uint16_t tag, uint32_t value) {
    const uint8_t e[12] = {uint8_t(tag), uint8_t(tag >> 8), 4, 0, 1, 0, 0, 0,
                           uint8_t(value), uint8_t(value >> 8), uint8_t(value >> 16), uint8_t(value >> 24)};
    tiff.insert(tiff.end(), e, e + 12);
  };
  entry(256, 19778), entry(257, 12), entry(278, 18761);
  EXPECT_NE(refused(tiff).find("strips or tiles larger than the image"), std::string::npos);
  tiff.resize(10), entry(256, 19778), entry(257, 12), entry(278, 0xffffffffu);  // TIFF's "one strip"
  EXPECT_EQ(refused(tiff), "");
  tiff.resize(10), entry(256, 16), entry(257, 12), entry(322, 1 << 20);  // a tile far beyond the image
  EXPECT_NE(refused(tiff).find("strips or tiles"), std::string::npos);
}

}  // namespace
}  // namespace dsmloop
