#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <chrono>
#include <thread>

#include "dsmloop/io/frame_stream.h"
#include "dsmloop/io/photometric.h"
#include "dsmloop/util/error.h"
#include "io_test_util.h"

using namespace dsmloop;
using namespace dsmloop::test;

namespace {
/// An in-memory dataset that counts image loads and can fail on chosen frames.
class CountingDataset : public Dataset {
 public:
  CountingDataset(size_t n, int w = 16, int h = 12) : n_(n) {
    calib_.width = w, calib_.height = h, calib_.fx = calib_.fy = 20, calib_.cx = w / 2.0, calib_.cy = h / 2.0;
    calib_.source = "memory";
  }
  size_t size() const override { return n_; }
  int64_t timestampNs(size_t i) const override { return 1000 + static_cast<int64_t>(i) * 100; }
  std::string frameName(size_t i) const override { return "f" + std::to_string(i) + ".png"; }
  cv::Mat loadImage(size_t i) const override {
    ++loads;
    if (i == corrupt_at) throw InputError(frameName(i), "cannot decode image (corrupt or not an image)");
    if (i == crash_at) throw std::runtime_error("disk on fire");
    return testImage(calib_.width, calib_.height, static_cast<int>(i));
  }
  std::optional<double> exposureMs(size_t i) const override { return 5.0 + i; }
  const CameraCalibration& calibration() const override { return calib_; }
  const PhotometricCalibration& photometric() const override { return photo; }
  std::string format() const override { return "memory"; }
  std::string path() const override { return "memory"; }

  mutable std::atomic<size_t> loads{0};
  size_t corrupt_at = static_cast<size_t>(-1);
  size_t crash_at = static_cast<size_t>(-1);
  PhotometricCalibration photo;

 private:
  size_t n_;
  CameraCalibration calib_;
};

bool waitFor(const std::function<bool()>& cond) {
  for (int i = 0; i < 2000 && !cond(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  return cond();
}
}  // namespace

TEST(FrameStream, DeliversAllFramesInOrder) {
  CountingDataset ds(30);
  FrameStream s(ds);
  EXPECT_EQ(s.camera().width, 16);
  size_t k = 0;
  while (auto f = s.next()) {
    EXPECT_EQ(f->index, k);
    EXPECT_EQ(f->t_ns, 1000 + static_cast<int64_t>(k) * 100);
    EXPECT_EQ(f->name, "f" + std::to_string(k) + ".png");
    ASSERT_TRUE(f->exposure_ms.has_value());
    EXPECT_DOUBLE_EQ(*f->exposure_ms, 5.0 + k);
    ASSERT_EQ(f->image.type(), CV_8U);
    EXPECT_EQ(cv::norm(f->image, testImage(16, 12, static_cast<int>(k)), cv::NORM_INF), 0.0);
    EXPECT_FALSE(f->corrupt);
    ++k;
  }
  EXPECT_EQ(k, 30u);
  EXPECT_FALSE(s.next().has_value());  // stays at the end
  EXPECT_EQ(s.skippedCount(), 0u);
  EXPECT_LE(s.maxQueued(), 8u);
}

TEST(FrameStream, QueueIsBounded) {
  CountingDataset ds(1000);
  FrameStreamOptions o;
  o.queue_capacity = 4;
  FrameStream s(ds, o);
  // The producer fills the queue, then waits: it never loads more than the capacity ahead.
  ASSERT_TRUE(waitFor([&] { return ds.loads >= 4; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(ds.loads.load(), 4u);
  ASSERT_TRUE(s.next().has_value());
  ASSERT_TRUE(waitFor([&] { return ds.loads >= 5; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(ds.loads.load(), 5u);
  EXPECT_EQ(s.maxQueued(), 4u);
  // Leaving with 995 frames unread: the destructor must not hang.
}

TEST(FrameStream, CorruptFrameIsReportedAndSkipped) {
  CountingDataset ds(10);
  ds.corrupt_at = 4;
  FrameStream s(ds);
  std::vector<size_t> got;
  while (auto f = s.next()) got.push_back(f->index);
  EXPECT_EQ(got, (std::vector<size_t>{0, 1, 2, 3, 5, 6, 7, 8, 9}));
  ASSERT_EQ(s.skippedCount(), 1u);
  const auto sk = s.skipped();
  EXPECT_EQ(sk[0].index, 4u);
  EXPECT_EQ(sk[0].name, "f4.png");
  EXPECT_NE(sk[0].reason.find("f4.png"), std::string::npos);
  EXPECT_NE(sk[0].reason.find("corrupt"), std::string::npos);
}

TEST(FrameStream, CorruptFrameCanBeDeliveredFlagged) {
  CountingDataset ds(5);
  ds.corrupt_at = 0;
  FrameStreamOptions o;
  o.return_corrupt = true;
  FrameStream s(ds, o);
  auto f = s.next();
  ASSERT_TRUE(f.has_value());
  EXPECT_TRUE(f->corrupt);
  EXPECT_TRUE(f->image.empty());
  EXPECT_EQ(f->index, 0u);
  EXPECT_NE(f->error.find("f0.png"), std::string::npos);
  f = s.next();
  ASSERT_TRUE(f.has_value());
  EXPECT_FALSE(f->corrupt);
  EXPECT_EQ(f->index, 1u);
  EXPECT_EQ(s.skippedCount(), 1u);
}

TEST(FrameStream, UnexpectedErrorsReachTheConsumer) {
  CountingDataset ds(10);
  ds.crash_at = 3;
  FrameStream s(ds);
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(s.next().has_value());
  EXPECT_THROW(s.next(), std::runtime_error);
  EXPECT_FALSE(s.next().has_value());
}

TEST(FrameStream, StopEarlyAndRestartNothing) {
  CountingDataset ds(500);
  for (int cap : {1, 2, 8}) {
    FrameStreamOptions o;
    o.queue_capacity = cap;
    FrameStream s(ds, o);
    ASSERT_TRUE(s.next().has_value());
    s.stop();
    s.stop();  // idempotent
    // After stop() at most what was already queued comes out, then the end.
    size_t rest = 0;
    while (s.next()) ++rest;
    EXPECT_LE(rest, static_cast<size_t>(cap));
  }
  FrameStreamOptions bad;
  bad.queue_capacity = 0;
  EXPECT_THROW(FrameStream(ds, bad), InputError);
}

TEST(FrameStream, PhotometricAndFloatOutput) {
  CountingDataset ds(3);
  FrameStreamOptions o;
  o.to_float = true;
  {
    FrameStream s(ds, o);
    auto f = s.next();
    ASSERT_TRUE(f.has_value());
    ASSERT_EQ(f->image.type(), CV_32F);
    cv::Mat expected;
    testImage(16, 12, 0).convertTo(expected, CV_32F);
    EXPECT_EQ(cv::norm(f->image, expected, cv::NORM_INF), 0.0);
  }
  ds.photo.inverse_response.resize(256);
  for (int i = 0; i < 256; ++i) ds.photo.inverse_response[i] = static_cast<float>(i * i / 255.0);
  ds.photo.vignette = cv::Mat(12, 16, CV_32F, cv::Scalar(0.5f));
  FrameStream s(ds);
  auto f = s.next();
  f = s.next();
  ASSERT_TRUE(f.has_value());
  ASSERT_EQ(f->image.type(), CV_32F);
  const cv::Mat raw = testImage(16, 12, 1);
  for (int y = 0; y < 12; y += 5)
    for (int x = 0; x < 16; x += 3) {
      const int I = raw.at<uint8_t>(y, x);
      // G^-1(I) / V, rounded to the irradiance grid (quarter grey levels): within half a step,
      // and exactly on the grid.
      const float v = f->image.at<float>(y, x);
      EXPECT_NEAR(v, I * I / 255.0 / 0.5, 0.5 / kIrradianceSteps + 1e-6);
      EXPECT_EQ(v * kIrradianceSteps, std::round(v * kIrradianceSteps));
    }
}

TEST(FrameStream, UndistortsIntoTheOutputCamera) {
  TempDir d("stream");
  makeEuroc(d.path(), 6, 64, 48);
  writeFile(d.path() / "mav0/cam0/sensor.yaml",
            "resolution: [64, 48]\nintrinsics: [40, 40, 31.5, 23.5]\ndistortion_model: radtan\n"
            "distortion_coefficients: [-0.2, 0.05, 0, 0]\n");
  auto ds = openDataset(d.path().string());
  FrameStream s(*ds);
  EXPECT_EQ(s.camera().width, 64);
  EXPECT_FALSE(s.undistorter().isIdentity());
  auto f = s.next();
  ASSERT_TRUE(f.has_value());
  const cv::Mat direct = s.undistorter().undistort(ds->loadImage(0));
  EXPECT_EQ(cv::norm(f->image, direct, cv::NORM_INF), 0.0);
  // A corrupt file in the middle of a real reader is skipped by name.
  writeFile(d.path() / "mav0/cam0/data/1100000000.png", "broken");
  auto ds2 = openDataset(d.path().string());
  FrameStream s2(*ds2);
  size_t n = 0;
  while (s2.next()) ++n;
  EXPECT_EQ(n, 5u);
  ASSERT_EQ(s2.skippedCount(), 1u);
  EXPECT_NE(s2.skipped()[0].reason.find("1100000000.png"), std::string::npos);
}
