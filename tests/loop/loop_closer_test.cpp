// Map correction (MapCorrection, applyCorrection) and the loop outputs (loops.csv).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "dsmloop/loop/loop_closer.h"
#include "dsmloop/loop/loop_io.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

PinholeCamera testCamera() {
  PinholeCamera c;
  c.width = 640;
  c.height = 480;
  c.fx = c.fy = 500;
  c.cx = 320;
  c.cy = 240;
  return c;
}

Keyframe makeKeyframe(int id, int segment, const SE3& T_world_cam) {
  Keyframe kf;
  kf.id = id;
  kf.segment = segment;
  kf.T_world_cam = T_world_cam;
  for (int i = 0; i < 20; ++i) {
    MapPoint p;
    p.u = 100.0f + 20.0f * i;
    p.v = 80.0f + 15.0f * i;
    p.idepth = 0.2f + 0.03f * i;
    kf.points.push_back(p);
  }
  CandidatePoint c;
  c.idepth_min = 0.1f;
  c.idepth_max = 0.5f;
  kf.candidates.push_back(c);
  return kf;
}

Vec3 worldPoint(const Keyframe& kf, const MapPoint& p, const PinholeCamera& cam) {
  return kf.T_world_cam * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
}

TEST(MapCorrection, KeyframeFollowsItsVertexOrTheNearestOneOfItsSegment) {
  MapCorrection corr;
  const Sim3 A(so3Exp(Vec3(0, 0.1, 0)), Vec3(1, 0, 0), 1.2), B(Quat::Identity(), Vec3(0, 2, 0), 0.9);
  corr.vertices = {{3, 0, A}, {7, 1, B}};
  EXPECT_TRUE(corr.forKeyframe(3, 0).matrix().isApprox(A.matrix()));
  EXPECT_TRUE(corr.forKeyframe(5, 0).matrix().isApprox(A.matrix()));   // newer, same segment: follows vertex 3
  EXPECT_TRUE(corr.forKeyframe(9, 1).matrix().isApprox(B.matrix()));
  EXPECT_TRUE(corr.forKeyframe(9, 0).matrix().isApprox(A.matrix()));   // skips the other segment's vertex 7
  // Older than every vertex of its segment (its segment's first keyframes were still in the window
  // when the loop closed): the segment's oldest vertex, not left behind.
  EXPECT_TRUE(corr.forKeyframe(1, 0).matrix().isApprox(A.matrix()));
  EXPECT_TRUE(corr.forKeyframe(5, 1).matrix().isApprox(B.matrix()));
  EXPECT_TRUE(corr.forKeyframe(4, 2).matrix().isApprox(Sim3().matrix()));  // a segment without a vertex: untouched
  corr.segment_merges = {{0, 1}};
  EXPECT_EQ(corr.mergedSegment(0), 1);
  EXPECT_EQ(corr.mergedSegment(2), 2);
}

TEST(MapCorrection, PointsMoveWithTheirHostAndReprojectionsStayTheSame) {
  const PinholeCamera cam = testCamera();
  Keyframe a = makeKeyframe(4, 0, SE3(so3Exp(Vec3(0.02, -0.05, 0.01)), Vec3(0.3, 0.1, -0.2)));
  Keyframe b = makeKeyframe(6, 0, SE3(so3Exp(Vec3(-0.01, 0.04, 0.0)), Vec3(0.5, 0.0, -0.1)));
  MapCorrection corr;
  const Sim3 C(so3Exp(Vec3(0.1, -0.2, 0.3)), Vec3(0.4, -1.0, 2.0), 1.37);
  corr.vertices = {{4, 0, C}};  // b is newer than the vertex: it gets the same correction
  std::vector<Vec3> before;
  std::vector<Vec2> in_b;
  for (const MapPoint& p : a.points) {
    before.push_back(worldPoint(a, p, cam));
    in_b.push_back(cam.project(b.T_world_cam.inverse() * before.back()));
  }
  const double fa = applyCorrection(corr, a);
  const double fb = applyCorrection(corr, b);
  EXPECT_NEAR(fa, 1.37, 1e-9);
  EXPECT_NEAR(fb, 1.37, 1e-9);
  EXPECT_NEAR(a.candidates[0].idepth_min, 0.1 / 1.37, 1e-6);
  for (size_t i = 0; i < a.points.size(); ++i) {
    const Vec3 after = worldPoint(a, a.points[i], cam);
    EXPECT_LT((after - C * before[i]).norm(), 1e-4 * (1 + after.norm()));   // the point moved with its host
    const Vec2 uv = cam.project(b.T_world_cam.inverse() * after);         // and b still sees it where it did
    EXPECT_LT((uv - in_b[i]).norm(), 1e-3);
  }
}

TEST(LoopsCsv, RoundTripOfTheAcceptedRowsAndBadFiles) {
  const std::string dir = (std::filesystem::temp_directory_path() / "dsmloop_loops_csv_test").string();
  std::filesystem::create_directories(dir);
  std::vector<LoopRecord> rs(3);
  rs[0].query_t_ns = 100; rs[0].match_t_ns = 10; rs[0].accepted = true;
  rs[1].query_t_ns = 200; rs[1].match_t_ns = 20; rs[1].reason = "few_matches";
  rs[2].query_t_ns = 300; rs[2].match_t_ns = 30; rs[2].accepted = true;
  writeLoopsCsv(dir + "/loops.csv", rs);
  const auto acc = readAcceptedLoops(dir + "/loops.csv");
  ASSERT_EQ(acc.size(), 2u);
  EXPECT_EQ(acc[0], (std::pair<int64_t, int64_t>(100, 10)));
  EXPECT_EQ(acc[1], (std::pair<int64_t, int64_t>(300, 30)));
  std::ofstream(dir + "/bad.csv") << "t,x,y\n1,2,3\n";
  EXPECT_THROW(readAcceptedLoops(dir + "/bad.csv"), InputError);
  EXPECT_THROW(readAcceptedLoops(dir + "/missing.csv"), InputError);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace dsmloop
