// Direct refinement of a loop's Sim(3): from a corner-level estimate a few percent off, the
// photometric alignment of two rendered views (map points from the rendered depth, each view in
// its own map scale) recovers the true Sim(3) much closer; a wrong start is refused; bad input
// is refused; the result is deterministic.
#include <gtest/gtest.h>

#include <memory>

#include "dsmloop/loop/direct_loop_refine.h"
#include "loop_test_scene.h"
#include "dsmloop/synth/motion.h"
#include "dsmloop/synth/renderer.h"
#include "dsmloop/synth/scene.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

double rotationErrorDeg(const Sim3& a, const Sim3& b) { return so3Log(a.quat() * b.quat().conjugate()).norm() * kRadToDeg; }

/// The loop tests' scene, the match view at another exposure (the affine model's job).
struct Pair : test::LoopTestScene {
  Pair() : test::LoopTestScene(1.2) {}

  /// Map points as the odometry selects them (high gradient, spread out) with the rendered depth
  /// in map units of metres / s (inverse depth s / z).
  static DirectLoopSide side(const synth::RenderedFrame& f, const PinholeCamera& cam, double s_units) {
    DirectLoopSide s;
    s.camera = cam;
    s.image = f.image;
    for (int y = 8; y < f.image.rows - 8; y += 6)
      for (int x = 8 + (y / 6) % 2 * 3; x < f.image.cols - 8; x += 6) {
        const float gx = f.image.at<uint8_t>(y, x + 1) - f.image.at<uint8_t>(y, x - 1);
        const float gy = f.image.at<uint8_t>(y + 1, x) - f.image.at<uint8_t>(y - 1, x);
        const float z = f.depth.at<float>(y, x);
        if (gx * gx + gy * gy < 400.0f || z <= 0) continue;
        s.points.push_back({static_cast<float>(x), static_cast<float>(y), static_cast<float>(s_units / z)});
      }
    return s;
  }
  DirectLoopSide query(double s_true) const { return side(query_frame, pinhole, s_true); }
  DirectLoopSide match() const { return side(match_frame, pinhole, 1.0); }
};

const Pair& pair() {
  static const Pair p;
  return p;
}

/// The truth moved as a corner-level estimate is: about a degree, a few percent of the depth, 3 % in scale.
Sim3 perturbed(const Sim3& truth) {
  const Quat dq(Eigen::AngleAxisd(1.0 / kRadToDeg, Vec3(0.3, 1.0, -0.2).normalized()));
  return Sim3(dq * truth.quat(), truth.translation() + Vec3(0.04, -0.03, 0.05), truth.scale() * 1.03);
}

TEST(DirectLoopRefine, RecoversAKnownSim3FromACornerLevelStart) {
  const Pair& p = pair();
  const double s_true = 1.6;
  const Sim3 truth = p.truth(s_true), start = perturbed(truth);
  const DirectLoopSide q = p.query(s_true), m = p.match();
  ASSERT_GT(q.points.size(), 1000u);
  ASSERT_GT(m.points.size(), 1000u);
  const DirectLoopResult r = refineLoopDirect(q, m, start, DirectLoopOptions{});
  ASSERT_TRUE(r.ok) << r.reason;
  EXPECT_GT(r.explained_query, 0.8);
  EXPECT_GT(r.explained_match, 0.8);
  EXPECT_GE(r.scale_pairs, 100);
  // The start is off by 1 degree, 7 cm and 3 %; the direct fit must be far closer.
  EXPECT_LT(rotationErrorDeg(r.S_match_query, truth), 0.1);
  EXPECT_LT((r.S_match_query.translation() - truth.translation()).norm(), 0.005)
      << r.S_match_query.translation().transpose() << " vs " << truth.translation().transpose();
  EXPECT_NEAR(r.S_match_query.scale(), s_true, 0.005 * s_true);
}

TEST(DirectLoopRefine, AStartFarFromTheTruthIsRefused) {
  const Pair& p = pair();
  const Sim3 truth = p.truth(1.0);
  // 20 degrees and half a metre off: beyond what a verified loop can be; the alignment either
  // fails or ends far from the start, and the start is returned unchanged.
  const Quat dq(Eigen::AngleAxisd(20.0 / kRadToDeg, Vec3::UnitY()));
  const Sim3 wrong(dq * truth.quat(), truth.translation() + Vec3(0.5, 0.0, 0.2), 1.0);
  const DirectLoopResult r = refineLoopDirect(p.query(1.0), p.match(), wrong, DirectLoopOptions{});
  EXPECT_FALSE(r.ok);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_EQ(r.S_match_query.translation(), wrong.translation());
}

TEST(DirectLoopRefine, UnrelatedViewsAreRefused) {
  const Pair& p = pair();
  const synth::Renderer ren(p.scene, *p.cam);
  const SE3 T_world_back = synth::poseFromYawPitchRoll(Vec3(0.0, 0.0, 1.3), M_PI, 0.0, 0.0);
  const synth::RenderedFrame back = ren.render(T_world_back, synth::RealismOptions{}, 1.0, 3);
  const DirectLoopSide other = Pair::side(back, p.pinhole, 1.0);
  const DirectLoopResult r = refineLoopDirect(p.query(1.0), other, perturbed(p.truth(1.0)), DirectLoopOptions{});
  EXPECT_FALSE(r.ok);
}

TEST(DirectLoopRefine, SameInputsGiveBitIdenticalResults) {
  const Pair& p = pair();
  const Sim3 start = perturbed(p.truth(1.3));
  const DirectLoopResult a = refineLoopDirect(p.query(1.3), p.match(), start, DirectLoopOptions{});
  const DirectLoopResult b = refineLoopDirect(p.query(1.3), p.match(), start, DirectLoopOptions{});
  ASSERT_TRUE(a.ok) << a.reason;
  EXPECT_EQ(a.S_match_query.translation(), b.S_match_query.translation());
  EXPECT_EQ(a.S_match_query.quat().coeffs(), b.S_match_query.quat().coeffs());
  EXPECT_EQ(a.S_match_query.scale(), b.S_match_query.scale());
}

TEST(DirectLoopRefine, BadInputIsRefusedWithoutCrashing) {
  const Pair& p = pair();
  const Sim3 start = perturbed(p.truth(1.0));
  DirectLoopSide empty_image = p.match();
  empty_image.image = cv::Mat();
  EXPECT_EQ(refineLoopDirect(p.query(1.0), empty_image, start, DirectLoopOptions{}).reason, "bad_input");
  DirectLoopSide no_points = p.match();
  no_points.points.clear();
  EXPECT_EQ(refineLoopDirect(p.query(1.0), no_points, start, DirectLoopOptions{}).reason, "bad_input");
  DirectLoopSide wrong_size = p.match();
  wrong_size.camera.width += 10;
  EXPECT_EQ(refineLoopDirect(p.query(1.0), wrong_size, start, DirectLoopOptions{}).reason, "bad_input");
  EXPECT_EQ(refineLoopDirect(p.query(1.0), p.match(), Sim3(Quat::Identity(), Vec3::Zero(), 0.0), DirectLoopOptions{}).reason,
            "bad_input");
  DirectLoopOptions bad;
  bad.min_explained = 2.0;
  EXPECT_THROW(refineLoopDirect(p.query(1.0), p.match(), start, bad), InputError);
}

}  // namespace
}  // namespace dsmloop
