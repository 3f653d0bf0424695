// Epipolar depth search on a rendered pair with a known relative pose.
#include "dsmloop/frontend/epipolar.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "dsmloop/frontend/point_selector.h"
#include "odometry_fixture.h"

using namespace dsmloop;

namespace {
struct Pair {
  ImagePyramid host, target;
  SE3 T_target_host;
  std::vector<CandidatePoint> cands;
  std::vector<float> true_idepth;
};

// Host at the base pose, target moved by `m` (in the host camera frame).
Pair makePair(const SE3& m) {
  Pair p;
  const SE3 T_wh = odo_test::basePose(), T_wt = T_wh * m;
  const auto fh = odo_test::synth().renderAt(T_wh), ft = odo_test::synth().renderAt(T_wt);
  p.host = ImagePyramid(fh.image, 1);
  p.target = ImagePyramid(ft.image, 1);
  p.T_target_host = T_wt.inverse() * T_wh;
  const PyramidLevel& L = p.host.level(0);
  PointSelectorOptions so;
  so.target_points = 1500;
  so.border = 8;
  const SelectedPoints sel = selectPoints(p.host, so, {}, selectionCellSize(L.width, L.height, so.target_points));
  for (const auto& px : sel.pixels) {
    const float id = odo_test::trueIdepth(fh.depth, px.x(), px.y());
    if (id <= 0.f) continue;
    CandidatePoint c;
    initCandidate(c, L, static_cast<float>(px.x()), static_cast<float>(px.y()));
    p.cands.push_back(c);
    p.true_idepth.push_back(id);
  }
  return p;
}

struct Stats {
  int n = 0, good = 0, good_accurate = 0, good_in_interval = 0;
  std::vector<double> rel_err;  // of the Good ones
};

Stats searchAll(const Pair& p, const SE3& T_th, double tol) {
  Stats s;
  const PinholeCamera cam = odo_test::camera();
  for (size_t i = 0; i < p.cands.size(); ++i) {
    const EpipolarResult r = searchEpipolar(p.cands[i], cam, p.target.level(0), T_th, 1.f, 0.f, EpipolarOptions{});
    ++s.n;
    if (r.status != EpipolarStatus::Good) continue;
    ++s.good;
    const double e = std::abs(r.idepth - p.true_idepth[i]) / p.true_idepth[i];
    s.rel_err.push_back(e);
    if (e <= tol) ++s.good_accurate;
    if (r.idepth_min <= p.true_idepth[i] && p.true_idepth[i] <= r.idepth_max) ++s.good_in_interval;
    EXPECT_LE(r.idepth_min, r.idepth);
    EXPECT_GE(r.idepth_max, r.idepth);
  }
  return s;
}
}  // namespace

TEST(Epipolar, InitCandidateSamplesThePattern) {
  cv::Mat img(20, 20, CV_32F);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 20; ++x) img.at<float>(y, x) = 4.f * x + 1.f * y;
  const ImagePyramid pyr(img, 1);
  CandidatePoint c;
  initCandidate(c, pyr.level(0), 10.f, 9.5f);
  EXPECT_EQ(c.u, 10.f);
  EXPECT_EQ(c.v, 9.5f);
  EXPECT_LT(c.idepth_max, 0.f);  // unbounded
  for (int k = 0; k < kPatternSize; ++k) {
    EXPECT_NEAR(c.intensity[static_cast<size_t>(k)], 4.f * (10 + kPattern[k][0]) + (9.5f + kPattern[k][1]), 1e-4f);
    EXPECT_NEAR(c.weight[static_cast<size_t>(k)], std::sqrt(1500.f / (1500.f + 17.f)), 1e-5f);
  }
  EXPECT_NEAR(c.grad_sq, 17.f, 1e-3f);
}

TEST(Epipolar, FindsTheTrueDepthWithTheExactPose) {
  // 5 cm sideways, exact relative pose.
  const Pair p = makePair(odo_test::motion(0.05, 0, 0));
  ASSERT_GT(p.cands.size(), 500u);
  Stats s = searchAll(p, p.T_target_host, 0.05);
  std::sort(s.rel_err.begin(), s.rel_err.end());
  const double median = s.rel_err.empty() ? 1.0 : s.rel_err[s.rel_err.size() / 2];
  std::printf("exact pose: %d candidates, %d Good, %d Good within 5 %%, %d with the true idepth in the interval, median error %.2f %%\n",
              s.n, s.good, s.good_accurate, s.good_in_interval, 100 * median);
  // Tolerances: >= 75 % Good; >= 70 % of all candidates Good AND within 5 % of the true inverse
  // depth; >= 90 % of the Good ones within 5 %; median error of the Good ones < 2 %.
  EXPECT_GE(s.good, 0.75 * s.n);
  EXPECT_GE(s.good_accurate, 0.70 * s.n);
  EXPECT_GE(s.good_accurate, 0.90 * s.good);
  EXPECT_LT(median, 0.02);
  // The +-1 px interval holds the true inverse depth for most Good matches.
  EXPECT_GE(s.good_in_interval, 0.80 * s.good);
}

TEST(Epipolar, RotationOnlyHasNoBaseline) {
  const Pair p = makePair(odo_test::motion(0.05, 0, 0));
  const SE3 rot = odo_test::motion(0, 0, 0, 0.01, 0.02, 0);
  int nob = 0;
  for (size_t i = 0; i < std::min<size_t>(p.cands.size(), 50); ++i)
    nob += searchEpipolar(p.cands[i], odo_test::camera(), p.target.level(0), rot, 1.f, 0.f, EpipolarOptions{}).status ==
           EpipolarStatus::NoBaseline;
  EXPECT_EQ(nob, static_cast<int>(std::min<size_t>(p.cands.size(), 50)));
}

TEST(Epipolar, WrongRotationGivesMostlyNoGoodMatch) {
  const Pair p = makePair(odo_test::motion(0.05, 0, 0));
  for (double deg : {5.0, 10.0}) {
    const SE3 wrong = odo_test::motion(0, 0, 0, deg * M_PI / 180.0, 0.3 * deg * M_PI / 180.0, 0) * p.T_target_host;
    const Stats s = searchAll(p, wrong, 0.05);
    std::printf("pose wrong by %.0f deg: %d candidates, %d Good, %d Good within 5 %%\n", deg, s.n, s.good, s.good_accurate);
    // "Mostly no Good match": < 20 % Good at 5 deg, < 10 % at 10 deg; almost none at the true depth.
    EXPECT_LT(s.good, (deg < 7 ? 0.20 : 0.10) * s.n) << deg;
    EXPECT_LT(s.good_accurate, 0.03 * s.n) << deg;
  }
}

// The interval's pixel error follows the gradient direction against the line: a pattern whose
// gradient points along the epipolar line is located to pixel_error, one on an edge that runs
// along the line (gradient across it) only to max_pixel_error.
TEST(Epipolar, IntervalWidensForAnEdgeAlongTheLine) {
  const PinholeCamera cam = odo_test::camera();
  // Smooth stripes: a sine of period 16 px across x (gradient along x) or across y.
  auto stripes = [&](bool along_x, float shift_px) {
    cv::Mat img(cam.height, cam.width, CV_8U);
    for (int y = 0; y < img.rows; ++y)
      for (int x = 0; x < img.cols; ++x) {
        // Amplitude varies slowly along the stripes so a match is unique along the line.
        const float s = along_x ? static_cast<float>(x) - shift_px : static_cast<float>(y);
        const float slow = static_cast<float>(x);
        img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(128 + 60 * std::sin(s * 2 * M_PI / 16) + 40 * std::sin(slow * 2 * M_PI / 97));
      }
    return img;
  };
  // Pure sideways translation: epipolar lines are horizontal (along x).
  const SE3 T_th(Eigen::Quaterniond::Identity(), Vec3(-0.1, 0, 0));
  EpipolarOptions eo;
  eo.min_quality = 1.0;  // stripes repeat: only the interval is under test here
  for (bool along_x : {true, false}) {
    const ImagePyramid host(stripes(along_x, 0.f), 1), target(stripes(along_x, 3.f), 1);
    CandidatePoint c;
    const float u = static_cast<float>(cam.width) / 2 + 4, v = static_cast<float>(cam.height) / 2 + 4;
    initCandidate(c, host.level(0), u, v);
    const EpipolarResult r = searchEpipolar(c, cam, target.level(0), T_th, 1.f, 0.f, eo);
    ASSERT_NE(r.status, EpipolarStatus::OutOfImage) << (along_x ? "gradient along the line" : "edge along the line");
    if (along_x)
      EXPECT_NEAR(r.pixel_error, eo.pixel_error, 0.05 * eo.pixel_error);
    else
      EXPECT_DOUBLE_EQ(r.pixel_error, eo.max_pixel_error);
  }
}
