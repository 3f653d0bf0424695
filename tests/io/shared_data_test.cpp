// Readers on the real data in ../shared/data (skipped when it is absent).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <filesystem>
#include <fstream>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"

using namespace dsmloop;
namespace fs = std::filesystem;

namespace {
fs::path shared(const std::string& name) { return fs::path(DSMLOOP_SHARED_DATA) / name; }

#define REQUIRE_SHARED(name)                                                              \
  if (!fs::exists(shared(name))) GTEST_SKIP() << "shared data " << shared(name).string() \
                                              << " is absent: test skipped";

/// Non-comment, non-empty lines of a file (counted here, independently of the readers).
std::vector<std::string> dataLines(const fs::path& p) {
  std::ifstream f(p);
  std::vector<std::string> out;
  std::string l;
  while (std::getline(f, l)) {
    if (!l.empty() && l.back() == '\r') l.pop_back();
    if (!l.empty() && l[0] != '#') out.push_back(l);
  }
  return out;
}
}  // namespace

TEST(SharedData, EurocMicro) {
  REQUIRE_SHARED("euroc_V1_01_micro");
  const fs::path root = shared("euroc_V1_01_micro");
  auto ds = openDataset(root.string());
  EXPECT_EQ(ds->format(), "euroc");
  const auto csv = dataLines(root / "mav0/cam0/data.csv");
  ASSERT_EQ(ds->size(), csv.size());
  EXPECT_EQ(ds->size(), 95u);
  EXPECT_EQ(ds->calibration().width, 752);
  EXPECT_EQ(ds->calibration().height, 480);
  EXPECT_EQ(ds->calibration().model, DistortionModel::RadTan);
  EXPECT_EQ(std::to_string(ds->timestampNs(0)), csv.front().substr(0, csv.front().find(',')));
  const cv::Mat img = ds->loadImage(0);
  EXPECT_EQ(img.cols, 752);
  EXPECT_EQ(img.type(), CV_8UC1);
  // Ground truth: every line of the ASL CSV, expressed for the camera.
  auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  const auto gt_lines = dataLines(root / "mav0/state_groundtruth_estimate0/data.csv");
  EXPECT_EQ(gt->size(), gt_lines.size());
  // The default output camera keeps 752x480.
  Undistorter u(ds->calibration(), ds->undistortOptions());
  EXPECT_EQ(u.output().width, 752);
  EXPECT_EQ(u.output().height, 480);
  // Camera 1 and its own T_BS.
  DatasetOptions o;
  o.camera = 1;
  auto ds1 = openDataset(root.string(), o);
  EXPECT_EQ(ds1->size(), dataLines(root / "mav0/cam1/data.csv").size());
  EXPECT_GT((ds1->calibration().T_body_cam.translation() - ds->calibration().T_body_cam.translation()).norm(), 0.05);
}

TEST(SharedData, EurocMicroReversed) {
  REQUIRE_SHARED("euroc_V1_01_micro");
  const fs::path root = shared("euroc_V1_01_micro");
  DatasetOptions o;
  o.reverse = true;
  auto rev = openDataset(root.string(), o);
  auto fwd = openDataset(root.string());
  ASSERT_EQ(rev->size(), fwd->size());
  const size_t n = fwd->size();
  for (size_t i = 0; i < n; ++i) {
    EXPECT_EQ(rev->timestampNs(i), fwd->timestampNs(n - 1 - i));
    EXPECT_EQ(rev->frameName(i), fwd->frameName(n - 1 - i));
  }
  for (size_t i = 1; i < n; ++i) EXPECT_LT(rev->timestampNs(i), rev->timestampNs(i - 1));
  EXPECT_EQ(cv::norm(rev->loadImage(0), fwd->loadImage(n - 1), cv::NORM_INF), 0.0);
}

TEST(SharedData, Kitti00) {
  REQUIRE_SHARED("kitti00_0-199");
  const fs::path root = shared("kitti00_0-199");
  auto ds = openDataset(root.string());
  EXPECT_EQ(ds->format(), "kitti");
  EXPECT_EQ(ds->size(), 200u);
  EXPECT_DOUBLE_EQ(ds->calibration().fx, 718.856);
  EXPECT_DOUBLE_EQ(ds->calibration().cx, 607.1928);
  EXPECT_EQ(ds->calibration().width, 1241);
  EXPECT_EQ(ds->calibration().height, 376);
  const auto times = dataLines(root / "times.txt");
  EXPECT_EQ(ds->timestampNs(1), static_cast<int64_t>(std::llround(std::stod(times[1]) * 1e9)));
  auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  EXPECT_EQ(gt->size(), dataLines(root / "poses.txt").size());
  EXPECT_EQ(gt->size(), 200u);
  EXPECT_EQ(gt->t_ns[199], ds->timestampNs(199));
  EXPECT_EQ(readDatasetGroundTruth(root.string()).size(), 200u);
  FrameStream s(*ds);
  EXPECT_TRUE(s.undistorter().isIdentity());  // rectified images
}

TEST(SharedData, DeskJpgRgbToGrey) {
  REQUIRE_SHARED("desk_checkerboard");
  const fs::path root = shared("desk_checkerboard");
  auto ds = openDataset(root.string());
  EXPECT_EQ(ds->format(), "euroc");
  EXPECT_EQ(ds->size(), 736u);
  const cv::Mat colour = cv::imread((root / "mav0/cam0/data" / ds->frameName(10)).string(), cv::IMREAD_COLOR);
  ASSERT_EQ(colour.channels(), 3);
  cv::Mat grey;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  const cv::Mat img = ds->loadImage(10);
  ASSERT_EQ(img.type(), CV_8UC1);
  EXPECT_EQ(img.cols, 752);
  EXPECT_LE(cv::norm(img, grey, cv::NORM_INF), 2.0);
  auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  EXPECT_EQ(gt->size(), 736u);
  EXPECT_NE(ds->groundTruthSource().find("state_groundtruth_estimate0"), std::string::npos);
  // The ASL CSV and groundtruth_tum.txt agree (T_BS is the identity).
  const auto tum = dataLines(root / "groundtruth_tum.txt");
  std::istringstream is(tum[5]);
  double t, x, y, z;
  is >> t >> x >> y >> z;
  EXPECT_NEAR(gt->T_world_cam[5].translation().x(), x, 1e-9);
  EXPECT_NEAR(gt->T_world_cam[5].translation().z(), z, 1e-9);
  // Cuts.
  DatasetOptions o;
  o.start = 100, o.end = 200, o.max_frames = 30;
  auto cut = openDataset(root.string(), o);
  EXPECT_EQ(cut->size(), 30u);
  EXPECT_EQ(cut->timestampNs(0), ds->timestampNs(100));
}
