// Corner depths for the loop closure (mapping/corner_depths.h): a corner's own point first, else
// the nearest local-map point projected into the keyframe within the radius, the nearer surface
// when two points fall on one pixel, nothing beyond the radius.
#include "dsmloop/mapping/corner_depths.h"

#include <gtest/gtest.h>

namespace {
using namespace dsmloop;

KeyframeCorner corner(float u, float v) {
  KeyframeCorner c;
  c.u = u;
  c.v = v;
  return c;
}

TEST(CornerDepths, OwnPointThenNearestLocalMapPointWithinTheRadius) {
  const PinholeCamera cam{64, 48, 50, 50, 32, 24};
  Keyframe kf;
  kf.id = 1;
  kf.T_world_cam = SE3(Quat::Identity(), Vec3(0.5, 0, 0));  // 0.5 to the right of the host
  kf.corners = {corner(10, 10), corner(30, 20), corner(50, 40), corner(5, 40)};
  MapPoint own;
  own.u = 10, own.v = 10, own.idepth = 0.25f, own.is_corner = true, own.corner_index = 0;
  kf.points.push_back(own);
  Keyframe host;
  host.id = 0;  // at the origin
  // A point seen by kf 2 px from corner 1 at depth 2, and two points 1 px from corner 2, depths 4 and 3.
  auto hostPoint = [&](double u_kf, double v_kf, double z) {
    const Vec3 X_kf = cam.unproject(Vec2(u_kf, v_kf)) * z;
    const Vec3 X_host = kf.T_world_cam * X_kf;  // host frame = world
    const Vec2 uv = cam.project(X_host);
    MapPoint p;
    p.u = static_cast<float>(uv.x()), p.v = static_cast<float>(uv.y()), p.idepth = static_cast<float>(1.0 / X_host.z());
    host.points.push_back(p);
  };
  hostPoint(32, 20, 2.0);
  hostPoint(51, 40, 4.0);
  hostPoint(51, 40, 3.0);
  hostPoint(5, 46, 5.0);  // 6 px from corner 3: beyond the radius
  const std::vector<double> own_only = cornerDepths(kf, {&host}, cam, 0.0);
  EXPECT_EQ(own_only, std::vector<double>({0.25, 0, 0, 0}));
  const std::vector<double> d = cornerDepths(kf, {&host, &kf}, cam, 3.0);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_DOUBLE_EQ(d[0], 0.25);
  EXPECT_NEAR(d[1], 1.0 / 2.0, 1e-5);
  EXPECT_NEAR(d[2], 1.0 / 3.0, 1e-5);  // the nearer of the two
  EXPECT_EQ(d[3], 0.0);
}

}  // namespace
