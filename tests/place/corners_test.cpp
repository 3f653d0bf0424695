#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include <opencv2/imgproc.hpp>

#include "dsmloop/place/corners.h"
#include "dsmloop/util/error.h"
#include "place_test_util.h"

namespace dsmloop {
namespace {

struct Squares {
  cv::Mat img;
  std::vector<cv::Point2f> corners;  // true corner positions (pixel centres of the corner pixels)
};

// Bright filled squares on a dark background, one every 64 px; corners are the outer pixels.
Squares renderSquares(int w = 752, int h = 480) {
  Squares s;
  s.img = cv::Mat(h, w, CV_8UC1, cv::Scalar(40));
  for (int y0 = 40; y0 + 30 < h - 30; y0 += 64)
    for (int x0 = 40; x0 + 30 < w - 30; x0 += 64) {
      cv::rectangle(s.img, cv::Rect(x0, y0, 24, 24), cv::Scalar(210), cv::FILLED);
      for (int dy : {0, 23})
        for (int dx : {0, 23}) s.corners.emplace_back(static_cast<float>(x0 + dx), static_cast<float>(y0 + dy));
    }
  return s;
}

double nearest(const std::vector<cv::Point2f>& pts, cv::Point2f p) {
  double best = 1e9;
  for (const auto& q : pts) best = std::min(best, static_cast<double>(cv::norm(p - q)));
  return best;
}

TEST(Corners, LandOnSquareCornersAtMostOnePerCell) {
  const Squares s = renderSquares();
  CornerOptions opt;
  opt.max_cell_share = 1.0;
  const CornerSet set = extractCorners(s.img, opt);
  EXPECT_EQ(set.cells_x, (752 + 31) / 32);
  EXPECT_EQ(set.cells_y, 480 / 32);
  ASSERT_GT(set.corners.size(), 50u);
  std::set<int> cells;
  for (size_t i = 0; i < set.corners.size(); ++i) {
    const Corner& c = set.corners[i];
    EXPECT_LE(nearest(s.corners, c.px), 2.0) << "corner at " << c.px << " is not on a square corner";
    EXPECT_TRUE(cells.insert(c.cell).second) << "two corners in cell " << c.cell;
    EXPECT_EQ(c.cell, static_cast<int>(c.px.y) / 32 * set.cells_x + static_cast<int>(c.px.x) / 32);
    EXPECT_EQ(set.cell_corner[static_cast<size_t>(c.cell)], static_cast<int>(i));
    EXPECT_GE(c.score, opt.min_score);
    EXPECT_GE(c.angle_deg, 0.f);
    EXPECT_LT(c.angle_deg, 360.f);
    EXPECT_GE(c.px.x, opt.border_px);
    EXPECT_LT(c.px.x, 752 - opt.border_px);
  }
  int occupied = 0;
  for (int v : set.cell_corner) occupied += v >= 0;
  EXPECT_EQ(occupied, static_cast<int>(set.corners.size()));
  // A flat image has no corners at all.
  const CornerSet flat = extractCorners(cv::Mat(480, 752, CV_8UC1, cv::Scalar(90)), opt);
  EXPECT_TRUE(flat.corners.empty());
  EXPECT_EQ(flat.numCells(), set.numCells());
}

TEST(Corners, HarrisScoreAlsoWorks) {
  const Squares s = renderSquares();
  CornerOptions opt;
  opt.score = "harris";
  opt.min_score = 1000;
  opt.max_cell_share = 1.0;
  const CornerSet set = extractCorners(s.img, opt);
  ASSERT_GT(set.corners.size(), 50u);
  for (const Corner& c : set.corners) EXPECT_LE(nearest(s.corners, c.px), 2.0);
}

TEST(Corners, MaxCellShareAndMinScoreLimit) {
  const cv::Mat img = test::randomScene(3, 752, 480);
  CornerOptions opt;
  opt.max_cell_share = 1.0;
  opt.min_score = 0;
  const CornerSet all = extractCorners(img, opt);
  opt.max_cell_share = 0.1;
  const CornerSet few = extractCorners(img, opt);
  const size_t cap = static_cast<size_t>(std::floor(0.1 * few.numCells()));
  ASSERT_GT(all.corners.size(), cap);
  EXPECT_EQ(few.corners.size(), cap);
  // The kept ones are the best scoring cells.
  std::vector<float> scores;
  for (const Corner& c : all.corners) scores.push_back(c.score);
  std::sort(scores.rbegin(), scores.rend());
  for (const Corner& c : few.corners) EXPECT_GE(c.score, scores[cap - 1]);
  opt.max_cell_share = 1.0;
  opt.min_score = 1e9;
  EXPECT_TRUE(extractCorners(img, opt).corners.empty());
}

TEST(Corners, Deterministic) {
  const cv::Mat img = test::randomScene(5);
  const CornerSet a = extractCorners(img), b = extractCorners(img);
  ASSERT_EQ(a.corners.size(), b.corners.size());
  ASSERT_FALSE(a.corners.empty());
  for (size_t i = 0; i < a.corners.size(); ++i) {
    EXPECT_EQ(a.corners[i].px, b.corners[i].px);
    EXPECT_EQ(a.corners[i].descriptor, b.corners[i].descriptor);
    EXPECT_EQ(a.corners[i].angle_deg, b.corners[i].angle_deg);
  }
}

// Corners found again in a shifted, noisy copy carry nearly the same descriptor, and the
// orientation follows a 90 degree rotation of the image (so descriptors stay close).
TEST(Corners, DescriptorsRepeatUnderShiftAndRotation) {
  const cv::Mat img = test::randomScene(7);
  CornerOptions opt;
  opt.max_cell_share = 1.0;
  const CornerSet a = extractCorners(img, opt);
  const CornerSet b = extractCorners(test::perturb(img, 5, 3, 2.0, 1), opt);
  int matched = 0, close = 0;
  for (const Corner& ca : a.corners)
    for (const Corner& cb : b.corners)
      if (cv::norm(ca.px + cv::Point2f(5, 3) - cb.px) < 1.0) {
        ++matched;
        close += hammingDistance(ca.descriptor, cb.descriptor) < 40;
      }
  ASSERT_GT(matched, 20);
  EXPECT_GT(close, matched * 8 / 10);

  cv::Mat rot;
  cv::rotate(img, rot, cv::ROTATE_90_CLOCKWISE);  // (x, y) -> (h - 1 - y, x)
  const CornerSet r = extractCorners(rot, opt);
  int rmatched = 0, rclose = 0, angle_ok = 0;
  for (const Corner& ca : a.corners)
    for (const Corner& cr : r.corners) {
      const cv::Point2f expect(static_cast<float>(img.rows - 1) - ca.px.y, ca.px.x);
      if (cv::norm(expect - cr.px) < 1.0) {
        ++rmatched;
        rclose += hammingDistance(ca.descriptor, cr.descriptor) < 64;
        float d = std::fmod(cr.angle_deg - ca.angle_deg - 90.f + 720.f, 360.f);
        angle_ok += std::min(d, 360.f - d) < 10.f;
      }
    }
  ASSERT_GT(rmatched, 20);
  EXPECT_GT(angle_ok, rmatched * 8 / 10);
  EXPECT_GT(rclose, rmatched * 7 / 10);
}

TEST(Corners, BadInputRefused) {
  EXPECT_THROW(extractCorners(cv::Mat()), InputError);
  EXPECT_THROW(extractCorners(cv::Mat(100, 100, CV_8UC3, cv::Scalar(0, 0, 0))), InputError);
  CornerOptions opt;
  opt.cell_px = 0;
  EXPECT_THROW(opt.check(), InputError);
  opt = {};
  opt.score = "harris?";
  EXPECT_THROW(opt.check(), InputError);
  // A tiny image yields nothing but does not fail.
  EXPECT_TRUE(extractCorners(cv::Mat(20, 20, CV_8UC1, cv::Scalar(3))).corners.empty());
}

TEST(OrbFeatures, MultiScaleExtraction) {
  const cv::Mat img = test::randomScene(11);
  OrbFeatureOptions opt;
  opt.num_features = 500;
  const auto f = extractOrbFeatures(img, opt);
  ASSERT_GT(f.size(), 200u);
  EXPECT_LE(f.size(), 500u + 50u);  // cv::ORB may keep a few more after per-level rounding
  int max_octave = 0;
  for (const Corner& c : f) max_octave = std::max(max_octave, c.octave);
  EXPECT_GT(max_octave, 0);
  const auto g = extractOrbFeatures(img, opt);
  ASSERT_EQ(f.size(), g.size());
  for (size_t i = 0; i < f.size(); ++i) EXPECT_EQ(f[i].descriptor, g[i].descriptor);
  const cv::Mat m = descriptorsToMat({f[0].descriptor, f[1].descriptor});
  EXPECT_EQ(descriptorFromMat(m, 1), f[1].descriptor);
}

}  // namespace
}  // namespace dsmloop
