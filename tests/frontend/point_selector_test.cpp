// Point selection on a rendered room image: count near the target, spread over the image,
// none in corner cells, none in the border.
#include "dsmloop/frontend/point_selector.h"

#include <gtest/gtest.h>

#include <set>

#include "odometry_fixture.h"

using namespace dsmloop;

namespace {
struct Selection {
  ImagePyramid pyr;
  PointSelectorOptions opt;
  int cell = 0;
};

const Selection& roomSelection() {
  static const Selection s = [] {
    Selection r;
    const auto f = odo_test::synth().renderAt(odo_test::basePose());
    r.pyr = ImagePyramid(f.image, 3);
    r.cell = selectionCellSize(r.pyr.level(0).width, r.pyr.level(0).height, r.opt.target_points);
    return r;
  }();
  return s;
}
}  // namespace

TEST(PointSelector, CellSizeGivesAboutTheWantedNumberOfCells) {
  const int d = selectionCellSize(752, 480, 2000);
  const double cells = (752.0 / d) * (480.0 / d);
  EXPECT_GE(cells, 2000.0);
  EXPECT_LE(cells, 2.0 * 2000.0);
  EXPECT_GE(selectionCellSize(100, 100, 100000), 3);  // lower bound
}

TEST(PointSelector, CountIsNearTheTarget) {
  const Selection& s = roomSelection();
  const SelectedPoints pts = selectPoints(s.pyr, s.opt, {}, s.cell);
  EXPECT_EQ(pts.cell_size, s.cell);
  // Tolerance: 0.5x .. 1.5x of target_points on a textured synthetic room.
  EXPECT_GE(static_cast<int>(pts.pixels.size()), s.opt.target_points / 2);
  EXPECT_LE(static_cast<int>(pts.pixels.size()), s.opt.target_points * 3 / 2);
  // At most one point per cell, each above the absolute gradient bound.
  std::set<std::pair<int, int>> cells;
  const PyramidLevel& L = s.pyr.level(0);
  for (const auto& p : pts.pixels) {
    EXPECT_TRUE(cells.insert({p.x() / s.cell, p.y() / s.cell}).second) << p.transpose();
    EXPECT_GT(L.grad_sq[static_cast<size_t>(p.y()) * L.width + p.x()], s.opt.min_gradient * s.opt.min_gradient);
  }
}

TEST(PointSelector, PointsSpreadOverTheTexturedImage) {
  const Selection& s = roomSelection();
  const SelectedPoints pts = selectPoints(s.pyr, s.opt, {}, s.cell);
  const PyramidLevel& L = s.pyr.level(0);
  // 4x4 regions of the image; every region with texture (a good share of pixels with a clear
  // gradient) holds at least a few points, and no region holds more than a third of them.
  constexpr int G = 4;
  int count[G][G] = {}, textured[G][G] = {}, total[G][G] = {};
  for (int y = 0; y < L.height; ++y)
    for (int x = 0; x < L.width; ++x) {
      const int gi = x * G / L.width, gj = y * G / L.height;
      ++total[gj][gi];
      if (L.grad_sq[static_cast<size_t>(y) * L.width + x] > 15.f * 15.f) ++textured[gj][gi];
    }
  for (const auto& p : pts.pixels) ++count[p.y() * G / L.height][p.x() * G / L.width];
  int regions_textured = 0;
  for (int j = 0; j < G; ++j)
    for (int i = 0; i < G; ++i) {
      EXPECT_LE(count[j][i], static_cast<int>(pts.pixels.size()) / 3) << i << " " << j;
      if (textured[j][i] < total[j][i] / 50) continue;  // < 2 % of pixels with a gradient > 15
      ++regions_textured;
      EXPECT_GE(count[j][i], 10) << "region " << i << "," << j << " textured " << textured[j][i];
    }
  EXPECT_GE(regions_textured, 12);  // the room image is textured almost everywhere
}

TEST(PointSelector, NoPointInACornerCellOrTheBorder) {
  const Selection& s = roomSelection();
  const PyramidLevel& L = s.pyr.level(0);
  const SelectedPoints all = selectPoints(s.pyr, s.opt, {}, s.cell);
  // Corners: every 7th selected point (so they sit in cells that would otherwise get a point),
  // plus a few at arbitrary sub-pixel positions.
  std::vector<Eigen::Vector2f> corners;
  for (size_t i = 0; i < all.pixels.size(); i += 7) corners.push_back(all.pixels[i].cast<float>() + Eigen::Vector2f(0.3f, 0.6f));
  corners.push_back(Eigen::Vector2f(100.5f, 200.9f));
  corners.push_back(Eigen::Vector2f(L.width - 1.f, L.height - 1.f));
  std::set<std::pair<int, int>> corner_cells;
  for (const auto& c : corners) corner_cells.insert({static_cast<int>(c.x()) / s.cell, static_cast<int>(c.y()) / s.cell});
  const SelectedPoints pts = selectPoints(s.pyr, s.opt, corners, s.cell);
  ASSERT_GT(pts.pixels.size(), 100u);
  EXPECT_LT(pts.pixels.size(), all.pixels.size());
  EXPECT_GE(pts.pixels.size() + corner_cells.size(), all.pixels.size());
  for (const auto& p : pts.pixels) {
    EXPECT_EQ(corner_cells.count({p.x() / s.cell, p.y() / s.cell}), 0u) << p.transpose();
  }
  // Border, default and wide.
  for (int border : {s.opt.border, 20}) {
    PointSelectorOptions o = s.opt;
    o.border = border;
    const SelectedPoints q = selectPoints(s.pyr, o, {}, s.cell);
    ASSERT_GT(q.pixels.size(), 100u);
    for (const auto& p : q.pixels) {
      EXPECT_GE(p.x(), border);
      EXPECT_GE(p.y(), border);
      EXPECT_LT(p.x(), L.width - border);
      EXPECT_LT(p.y(), L.height - border);
    }
  }
}

TEST(PointSelector, FlatImageGivesNoPoints) {
  const ImagePyramid flat(cv::Mat(120, 160, CV_8U, cv::Scalar(90)), 2);
  const SelectedPoints pts = selectPoints(flat, PointSelectorOptions{}, {}, 8);
  EXPECT_TRUE(pts.pixels.empty());
}
