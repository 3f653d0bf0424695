// Direct image alignment against a rendered reference with its true depth map.
#include "dsmloop/frontend/tracker.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "dsmloop/frontend/point_selector.h"
#include "odometry_fixture.h"

using namespace dsmloop;

namespace {
constexpr double kDeg = M_PI / 180.0;

struct Reference {
  SE3 T_wr;
  ImagePyramid pyr;
  std::vector<ReferencePoint> points;
};

const Reference& reference() {
  static const Reference r = [] {
    Reference ref;
    ref.T_wr = odo_test::basePose();
    const auto f = odo_test::synth().renderAt(ref.T_wr);
    ref.pyr = ImagePyramid(f.image, 5);
    const PyramidLevel& L = ref.pyr.level(0);
    PointSelectorOptions so;
    const SelectedPoints sel = selectPoints(ref.pyr, so, {}, selectionCellSize(L.width, L.height, so.target_points));
    for (const auto& px : sel.pixels) {
      const float id = odo_test::trueIdepth(f.depth, px.x(), px.y());
      if (id > 0.f) ref.points.push_back({static_cast<float>(px.x()), static_cast<float>(px.y()), id});
    }
    return ref;
  }();
  return r;
}

// The current frame: camera moved by `m` from the reference (in the reference camera frame).
SE3 currentPose(const SE3& m) { return reference().T_wr * m; }

double transErr(const SE3& a, const SE3& b) { return (a.inverse() * b).translation().norm(); }
double rotErrDeg(const SE3& a, const SE3& b) { return (a.inverse() * b).log().tail<3>().norm() / kDeg; }

// 3 cm right, 1 cm up, 2 cm forward, ~1.6 degrees of rotation.
const SE3 kMotion = odo_test::motion(0.03, -0.01, 0.02, 0.5 * kDeg, 1.2 * kDeg, -0.8 * kDeg);

// The frame rendered after kMotion, and its true pose relative to the reference.
struct Moved {
  ImagePyramid cur;
  SE3 T_true;  // T_cur_ref
};
const Moved& moved() {
  static const Moved m = [] {
    const SE3 T_wc = currentPose(kMotion);
    return Moved{ImagePyramid(odo_test::synth().renderAt(T_wc).image, 5), T_wc.inverse() * reference().T_wr};
  }();
  return m;
}

// A tracker with default options and the reference frame set.
Tracker referenceTracker() {
  Tracker tracker(odo_test::camera(), TrackerOptions{});
  tracker.setReference(&reference().pyr, reference().points);
  return tracker;
}
}  // namespace

TEST(Tracker, RecoversAKnownPoseFromIdentity) {
  const Reference& ref = reference();
  ASSERT_GT(ref.points.size(), 800u);
  const ImagePyramid& cur = moved().cur;
  const SE3& T_true = moved().T_true;

  const Tracker tracker = referenceTracker();
  EXPECT_EQ(tracker.referencePoints(), ref.points.size());
  const TrackResult res = tracker.track(cur, SE3(), 0, 0);
  const double et = transErr(res.T_cur_ref, T_true), er = rotErrDeg(res.T_cur_ref, T_true);
  std::printf("pose: error %.3f mm, %.4f deg (motion %.1f mm, %.2f deg); a %.4f b %.3f rmse %.2f inliers %.3f\n",
              1e3 * et, er, 1e3 * T_true.translation().norm(), T_true.log().tail<3>().norm() / kDeg, res.a, res.b,
              res.rmse, res.inlier_ratio);
  EXPECT_TRUE(res.ok);
  EXPECT_LT(et, 1e-3);   // 1 mm of 38 mm
  EXPECT_LT(er, 0.1);    // 0.1 degree of 1.6
  // No brightness change, but (a, b) are weakly determined on a narrow intensity range and take
  // up the contrast loss of the bilinear lookup in the current image (a < 0, b > 0, measured
  // a ~ -0.045, b ~ 3.7): loose bounds here; the exact affine test is below.
  EXPECT_NEAR(res.a, 0.0, 0.08);
  EXPECT_NEAR(res.b, 0.0, 7.0);
  EXPECT_NEAR(std::exp(res.a) * 100.0 + res.b, 100.0, 1.5);  // mid-grey maps to itself
  EXPECT_GT(res.inlier_ratio, 0.9);
  EXPECT_LT(res.rmse, 8.0);
  EXPECT_GT(res.flow_t, 1.0);
  EXPECT_GT(res.flow_rt, res.flow_t);  // the rotation adds flow here
}

TEST(Tracker, RecoversAffineBrightnessExactlyAtTheSamePose) {
  // Current = 1.2 * reference + 10 at the reference pose: every lookup falls on a pixel centre, so
  // nothing but the affine change separates the images.
  const Reference& ref = reference();
  cv::Mat img;
  odo_test::synth().renderAt(ref.T_wr).image.convertTo(img, CV_32F, 1.2, 10.0);  // float: no clipping at 255
  const ImagePyramid cur(img, 5);
  Tracker tracker(odo_test::camera(), TrackerOptions{});
  tracker.setReference(&ref.pyr, ref.points);
  const TrackResult res = tracker.track(cur, SE3(), 0, 0);
  std::printf("affine, same pose: a %.5f (log 1.2 = %.5f) b %.4f; pose %.4f mm %.5f deg rmse %.3f\n", res.a, std::log(1.2),
              res.b, 1e3 * res.T_cur_ref.translation().norm(), rotErrDeg(res.T_cur_ref, SE3()), res.rmse);
  EXPECT_TRUE(res.ok);
  EXPECT_NEAR(res.a, std::log(1.2), 0.005);
  EXPECT_NEAR(res.b, 10.0, 0.5);
  EXPECT_LT(res.T_cur_ref.translation().norm(), 1e-4);
  EXPECT_LT(rotErrDeg(res.T_cur_ref, SE3()), 0.01);
  EXPECT_LT(res.rmse, 0.5);
}

TEST(Tracker, RecoversAffineBrightnessWithMotion) {
  // The moved frame, plain and scaled by 1.2 plus 10: the estimates must differ by exactly that
  // transfer (a_s = a_0 + log 1.2, b_s = 1.2 b_0 + 10), and the pose must still be recovered.
  const Reference& ref = reference();
  const SE3 T_wc = currentPose(kMotion);
  const cv::Mat plain = odo_test::synth().renderAt(T_wc).image;
  cv::Mat img;
  plain.convertTo(img, CV_32F, 1.2, 10.0);
  const SE3 T_true = T_wc.inverse() * ref.T_wr;
  Tracker tracker(odo_test::camera(), TrackerOptions{});
  tracker.setReference(&ref.pyr, ref.points);
  const TrackResult r0 = tracker.track(ImagePyramid(plain, 5), SE3(), 0, 0);
  const TrackResult res = tracker.track(ImagePyramid(img, 5), SE3(), 0, 0);
  const double et = transErr(res.T_cur_ref, T_true), er = rotErrDeg(res.T_cur_ref, T_true);
  std::printf("affine, moved: a %.4f b %.3f (plain: a %.4f b %.3f); error %.3f mm %.4f deg\n", res.a, res.b, r0.a, r0.b, 1e3 * et, er);
  EXPECT_TRUE(res.ok);
  EXPECT_NEAR(res.a - r0.a, std::log(1.2), 0.01);
  EXPECT_NEAR(res.b, 1.2 * r0.b + 10.0, 1.0);
  EXPECT_NEAR(res.a, std::log(1.2), 0.08);  // absolute, with the bias of the plain case
  EXPECT_LT(et, 1e-3);
  EXPECT_LT(er, 0.1);
}

TEST(Tracker, WildlyWrongStartIsNotAcceptedAsGood) {
  const ImagePyramid& cur = moved().cur;
  const SE3& T_true = moved().T_true;
  const Tracker tracker = referenceTracker();
  for (const SE3& off : {odo_test::motion(0.4, 0.2, 0, 0, 25 * kDeg, 0), odo_test::motion(0, 0, 0, 0, 0, 60 * kDeg),
                         odo_test::motion(-0.5, 0, 0.3, 20 * kDeg, 0, 0)}) {
    const TrackResult res = tracker.track(cur, off * T_true, 0, 0);
    const double et = transErr(res.T_cur_ref, T_true), er = rotErrDeg(res.T_cur_ref, T_true);
    std::printf("wrong start: ok %d error %.1f mm %.2f deg rmse %.2f inliers %.3f\n", res.ok, 1e3 * et, er, res.rmse, res.inlier_ratio);
    // It must call this lost (not ok), end clearly off (> 20 x the tolerances of the good case)
    // and with a much worse fit than the converged one (rmse ~5, inliers ~0.93).
    EXPECT_FALSE(res.ok) << "a wildly wrong start reported as a good track";
    EXPECT_TRUE(et > 0.02 || er > 2.0) << "converged from a wildly wrong start?";
    EXPECT_GT(res.rmse, 9.0);
    EXPECT_LT(res.inlier_ratio, 0.8);
  }
}

TEST(Tracker, CoarseCostRanksTheTruePoseFirst) {
  const ImagePyramid& cur = moved().cur;
  const SE3& T_true = moved().T_true;
  const Tracker tracker = referenceTracker();
  const double c_true = tracker.coarseCost(cur, T_true, 0, 0);
  EXPECT_LT(c_true, tracker.coarseCost(cur, odo_test::motion(0.2, 0, 0) * T_true, 0, 0));
  EXPECT_LT(c_true, tracker.coarseCost(cur, odo_test::motion(0, 0, 0, 0, 10 * kDeg, 0) * T_true, 0, 0));
}

TEST(Tracker, TooFewPointsIsNotOk) {
  const Reference& ref = reference();
  Tracker tracker(odo_test::camera(), TrackerOptions{});
  EXPECT_FALSE(tracker.hasReference());
  tracker.setReference(&ref.pyr, std::vector<ReferencePoint>(ref.points.begin(), ref.points.begin() + 10));
  EXPECT_TRUE(tracker.hasReference());
  const ImagePyramid cur(odo_test::synth().renderAt(ref.T_wr).image, 5);
  const TrackResult r = tracker.track(cur, SE3(), 0, 0);
  EXPECT_FALSE(r.ok);  // < 20 points
  EXPECT_GE(r.rmse, TrackerOptions{}.lost_rmse);  // no fit, not a perfect one (was 0)
  EXPECT_EQ(r.points, 0);
}

// On a uniform image the affine parameters could absorb everything (a -> -17, b = 128, RMSE 0);
// the tracker must call that lost (bound on |a|, TrackerOptions::max_affine_a).
TEST(Tracker, FlatImageIsNotOk) {
  const Reference& ref = reference();
  Tracker tracker(odo_test::camera(), TrackerOptions{});
  tracker.setReference(&ref.pyr, ref.points);
  const ImagePyramid flat(cv::Mat(ref.pyr.level(0).height, ref.pyr.level(0).width, CV_8U, cv::Scalar(128)), 5);
  const TrackResult rf = tracker.track(flat, SE3(), 0, 0);
  std::printf("flat: ok %d a %.4f b %.3f rmse %.3f inliers %.3f\n", rf.ok, rf.a, rf.b, rf.rmse, rf.inlier_ratio);
  EXPECT_FALSE(rf.ok);
}

// A turn that takes part of the reference out of the image: visible_ratio is the share of the
// reference points that project into it at the fit, and the inliers are counted against all
// points (those that left count as outliers), so the keyframe rule can judge the visible ones.
TEST(Tracker, VisibleRatioCountsThePointsStillInView) {
  const Reference& ref = reference();
  const SE3 turn = odo_test::motion(0.02, 0, 0, 0, 12 * kDeg, 0);
  const SE3 T_wc = currentPose(turn);
  const ImagePyramid cur(odo_test::synth().renderAt(T_wc).image, 5);
  const SE3 T_true = T_wc.inverse() * ref.T_wr;
  const PinholeCamera cam = odo_test::camera();
  size_t inside = 0;
  for (const ReferencePoint& p : ref.points) {
    const Vec3 X = T_true * (cam.unproject(Vec2(p.u, p.v)) / static_cast<double>(p.idepth));
    if (X.z() > 0 && cam.inImage(cam.project(X), 2)) ++inside;
  }
  const double expected = static_cast<double>(inside) / static_cast<double>(ref.points.size());
  ASSERT_LT(expected, 0.9) << "the turn should take a part of the reference out of view";
  ASSERT_GT(expected, 0.3);
  const TrackResult res = referenceTracker().track(cur, T_true, 0, 0);
  std::printf("turn: visible %.3f (expected %.3f) inliers %.3f ok %d\n", res.visible_ratio, expected, res.inlier_ratio, res.ok);
  EXPECT_TRUE(res.ok);
  EXPECT_NEAR(res.visible_ratio, expected, 0.02);
  EXPECT_LE(res.inlier_ratio, res.visible_ratio + 1e-9);
  EXPECT_GT(res.inlier_ratio / res.visible_ratio, 0.85);  // the points still in view fit
}

TEST(Tracker, ExplainedShareIsInliersOverTheVisiblePoints) {
  TrackResult r;
  r.inliers = 450;
  r.visible = 900;
  EXPECT_DOUBLE_EQ(explainedShare(r), 0.5);
  r.visible = 0;  // nothing in view explains nothing
  EXPECT_DOUBLE_EQ(explainedShare(r), 0.0);
  // A real fit: the counts agree with the ratios, and inliers are among the visible points.
  const Tracker tracker = referenceTracker();
  const TrackResult fit = tracker.track(moved().cur, SE3(), 0, 0);
  ASSERT_TRUE(fit.ok);
  EXPECT_LE(fit.inliers, fit.visible);
  EXPECT_NEAR(fit.inlier_ratio, static_cast<double>(fit.inliers) / fit.points, 1e-12);
  EXPECT_NEAR(fit.visible_ratio, static_cast<double>(fit.visible) / tracker.referencePoints(), 1e-12);
  EXPECT_GT(explainedShare(fit), 0.95);
}

// A pose that puts reference points behind the camera: the explained share stays a share of the
// visible points (at most 1), whatever the inlier ratio's denominator does.
TEST(Tracker, ExplainedShareIsAtMostOneWhenPointsAreBehindTheCamera) {
  const Tracker tracker = referenceTracker();
  const TrackResult r = tracker.track(moved().cur, odo_test::motion(0, 0, -3.0, 0, 0, 0) * moved().T_true, 0, 0);
  std::printf("behind: points %d of %zu in front, inliers %d, visible %d, explained %.3f\n", r.points, tracker.referencePoints(),
              r.inliers, r.visible, explainedShare(r));
  EXPECT_LE(r.inliers, r.visible);
  EXPECT_LE(explainedShare(r), 1.0);
}

// The kept fit is replaced by the start that converges to the truth (it explains most of the
// visible points), not by one that ends in another wrong minimum; with only wrong starts it stays.
TEST(Tracker, MoreStartsKeepTheFitThatExplainsTheMostPoints) {
  const ImagePyramid& cur = moved().cur;
  const SE3& T_true = moved().T_true;
  const Tracker tracker = referenceTracker();
  const SE3 wrong1 = odo_test::motion(0.4, 0.2, 0, 0, 25 * kDeg, 0) * T_true;
  const SE3 wrong2 = odo_test::motion(0, 0, 0, 0, 0, 60 * kDeg) * T_true;
  const SE3 near = odo_test::motion(0.01, 0, 0, 0, 1.0 * kDeg, 0) * T_true;
  const TrackResult from_wrong = tracker.track(cur, wrong1, 0, 0);
  std::printf("kept fit from a wrong start: explains %.3f\n", explainedShare(from_wrong));
  ASSERT_LT(explainedShare(from_wrong), 0.8);

  TrackResult best = from_wrong;
  EXPECT_EQ(keepMostExplaining(tracker, cur, {wrong2, near}, 0, 0, 0.02, best), 1);
  std::printf("after more starts: explains %.3f, error %.2f mm %.3f deg\n", explainedShare(best),
              1e3 * transErr(best.T_cur_ref, T_true), rotErrDeg(best.T_cur_ref, T_true));
  EXPECT_TRUE(best.ok);
  EXPECT_GT(explainedShare(best), 0.9);
  EXPECT_LT(transErr(best.T_cur_ref, T_true), 0.002);
  EXPECT_LT(rotErrDeg(best.T_cur_ref, T_true), 0.05);

  TrackResult kept = from_wrong;
  EXPECT_EQ(keepMostExplaining(tracker, cur, {wrong2}, 0, 0, 0.02, kept), -1);
  EXPECT_EQ(kept.T_cur_ref.translation(), from_wrong.T_cur_ref.translation());
  EXPECT_EQ(kept.rmse, from_wrong.rmse);
}

TEST(Tracker, PointsInViewAreTheReferencePointsInTheFramesCoordinates) {
  const Reference& ref = reference();
  const PinholeCamera cam = odo_test::camera();
  Tracker tracker(cam, TrackerOptions{});
  tracker.setReference(&ref.pyr, ref.points);
  // At the reference itself: every reference point, at its pixel and depth (ray / idepth).
  const std::vector<Eigen::Vector3f> same = tracker.pointsInView(SE3());
  ASSERT_EQ(same.size(), tracker.referencePoints());
  size_t matched = 0;
  for (const Eigen::Vector3f& X : same) {
    const Vec2 uv = cam.project(X.cast<double>());
    for (const ReferencePoint& p : ref.points)
      if (std::abs(uv.x() - p.u) < 1e-3 && std::abs(uv.y() - p.v) < 1e-3 && std::abs(1.0 / X.z() - p.idepth) < 1e-4 * p.idepth) {
        ++matched;
        break;
      }
  }
  EXPECT_EQ(matched, same.size());
  // Moved 30 degrees to the side: the points that left the image are gone, the others moved with the camera.
  const SE3 T_cur_ref = odo_test::motion(0, 0, 0, 0, 30 * kDeg, 0).inverse();
  const std::vector<Eigen::Vector3f> turned = tracker.pointsInView(T_cur_ref);
  EXPECT_LT(turned.size(), same.size());
  EXPECT_GT(turned.size(), 0u);
  for (const Eigen::Vector3f& X : turned) EXPECT_TRUE(cam.inImage(cam.project(X.cast<double>()), 0));
}

TEST(Tracker, TDistributionRecoversTheKnownPoseAlsoWithAnOccluder) {
  // robust tdist (a t fitted per level): the same bounds as with Huber on the clean frame; with
  // a bright band painted over a tenth of the current frame (an occluder) still within 2 mm.
  const Reference& ref = reference();
  TrackerOptions o;
  o.robust = "tdist";
  Tracker tracker(odo_test::camera(), o);
  tracker.setReference(&ref.pyr, ref.points);
  const SE3 T_wc = currentPose(kMotion);
  cv::Mat img = odo_test::synth().renderAt(T_wc).image.clone();
  const SE3& T_true = moved().T_true;
  for (const bool occluded : {false, true}) {
    if (occluded) img(cv::Rect(img.cols / 3, 0, img.cols / 10, img.rows)).setTo(cv::Scalar(250));
    const ImagePyramid cur(img, 5);
    const TrackResult res = tracker.track(cur, SE3(), 0, 0);
    const double et = transErr(res.T_cur_ref, T_true), er = rotErrDeg(res.T_cur_ref, T_true);
    std::printf("tdist%s: error %.3f mm, %.4f deg; rmse %.2f inliers %.3f; t nu %.2f sigma %.2f\n",
                occluded ? " (occluded)" : "", 1e3 * et, er, res.rmse, res.inlier_ratio, res.tdist_nu, res.tdist_sigma);
    EXPECT_TRUE(res.ok);
    EXPECT_LT(et, occluded ? 2e-3 : 1e-3);
    EXPECT_LT(er, 0.1);
    EXPECT_GT(res.tdist_nu, 0.5);
    EXPECT_GT(res.tdist_sigma, 0.0);
    EXPECT_LT(res.tdist_sigma, 10.0);
  }
}
