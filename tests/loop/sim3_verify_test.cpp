// Loop-candidate verification: the relative Sim(3) of two rendered views with known poses and
// different map scales, the robust refinement under outliers, rejection of unrelated views,
// determinism, and bad input.
#include <gtest/gtest.h>

#include <cstring>
#include <memory>
#include <random>

#include "../place/place_test_util.h"
#include "loop_test_scene.h"
#include "dsmloop/loop/sim3_verify.h"
#include "dsmloop/synth/motion.h"
#include "dsmloop/synth/renderer.h"
#include "dsmloop/synth/scene.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
/// Direct index at the first level below the root: with ~150 grid corners per keyframe, deeper
/// nodes split true matches apart (depth 2 of the shipped k = 10 vocabulary loses a third of them).
constexpr int kFeatureDepth = 1;

double rotationErrorDeg(const Sim3& a, const Sim3& b) { return so3Log(a.quat() * b.quat().conjugate()).norm() * kRadToDeg; }

/// The shipped vocabulary, or (when absent) one trained on random scenes.
const Vocabulary& vocabulary() {
  static const Vocabulary voc = [] {
    const std::string p = findDefaultVocabulary(DSMLOOP_SOURCE_DIR);
    if (!p.empty()) return Vocabulary::load(p);
    std::vector<std::vector<OrbDescriptor>> train;
    for (uint64_t s = 300; s < 312; ++s) {
      std::vector<OrbDescriptor> d;
      for (const Corner& c : extractOrbFeatures(test::randomScene(s))) d.push_back(c.descriptor);
      train.push_back(d);
    }
    VocabularyOptions vo;
    vo.k = 8;
    vo.L = 3;
    return Vocabulary::train(train, vo);
  }();
  return voc;
}

/// Corners of `image` with descriptors and the direct index; idepth from `depth_of(px)` (0 = none).
template <class DepthOf>
LoopView makeView(const cv::Mat& image, const PinholeCamera& cam, DepthOf depth_of) {
  LoopView v;
  v.camera = cam;
  const CornerSet cs = extractCorners(image);
  for (const Corner& c : cs.corners) {
    v.px.emplace_back(c.px.x, c.px.y);
    v.descriptors.push_back(c.descriptor);
    v.angle_deg.push_back(c.angle_deg);
    v.idepth.push_back(depth_of(v.px.back()));
  }
  BowVector bow;
  vocabulary().transform(v.descriptors, bow, &v.features, kFeatureDepth);
  return v;
}

/// The room scene rendered from two nearby poses with an ideal pinhole camera.
struct RenderedPair : test::LoopTestScene {
  cv::Mat img_query = query_frame.image, img_match = match_frame.image;

  /// Metric z-depth of the surface seen at pixel px from T_world_cam (0 when nothing is hit).
  double depthAt(const SE3& T_world_cam, const Vec2& px) const {
    const Vec3 dir = T_world_cam.rotation() * pinhole.unproject(px);
    const auto hit = scene.intersect(T_world_cam.translation(), dir);
    return hit ? hit->t : 0.0;
  }

  /// Query map units = metres / s_true; `keep(i)` decides which corners get a depth.
  LoopView query(double s_true, double keep_share = 1.0) const {
    int i = 0;
    return makeView(img_query, pinhole, [&](const Vec2& px) {
      const bool keep = (i++ % 100) < keep_share * 100;
      const double z = depthAt(T_world_query, px);
      return keep && z > 0 ? s_true / z : 0.0;
    });
  }
  LoopView match(double keep_share = 1.0) const {
    int i = 0;
    return makeView(img_match, pinhole, [&](const Vec2& px) {
      const bool keep = (i++ % 100) < keep_share * 100;
      const double z = depthAt(T_world_match, px);
      return keep && z > 0 ? 1.0 / z : 0.0;
    });
  }
};

const RenderedPair& pair() {
  static const RenderedPair p;
  return p;
}

void expectNear(const Sim3& est, const Sim3& truth, double rot_deg, double rel_t, double rel_s) {
  EXPECT_LT(rotationErrorDeg(est, truth), rot_deg);
  EXPECT_LT((est.translation() - truth.translation()).norm(), rel_t * truth.translation().norm())
      << est.translation().transpose() << " vs " << truth.translation().transpose();
  EXPECT_NEAR(est.scale(), truth.scale(), rel_s * truth.scale());
}

TEST(Sim3Verify, TwoWayPnpRecoversAKnownSim3WithScale) {
  const RenderedPair& p = pair();
  const double s_true = 1.7;
  const LoopView q = p.query(s_true), m = p.match();
  ASSERT_GT(q.size(), 80u);
  ASSERT_GT(m.size(), 80u);
  const Sim3VerifyResult r = verifyLoop(q, m, Sim3VerifyOptions{}, 1);
  std::printf("corners %zu / %zu: orb %d, pnp %d / %d (rot. disagreement %.3f deg), projection %d, inliers %d, "
              "mean residual %.3f px, scale %.4f, rot err %.4f deg, t err %.4f of %.3f\n",
              q.size(), m.size(), r.orb_matches, r.pnp_inliers_query, r.pnp_inliers_match,
              r.rotation_disagreement_deg, r.projection_matches, r.sim3_inliers, r.mean_residual_px, r.scale,
              rotationErrorDeg(r.S_match_query, p.truth(s_true)),
              (r.S_match_query.translation() - p.truth(s_true).translation()).norm(),
              p.truth(s_true).translation().norm());
  ASSERT_TRUE(r.accepted) << r.reason;
  EXPECT_EQ(r.reason, "");
  EXPECT_GE(r.pnp_inliers_query, 15);
  EXPECT_GE(r.pnp_inliers_match, 15);
  EXPECT_LT(r.rotation_disagreement_deg, 1.0);
  EXPECT_EQ(r.scale, r.S_match_query.scale());
  EXPECT_EQ(static_cast<int>(r.inliers.size()), r.sim3_inliers);
  EXPECT_LE(r.mean_residual_px, 1.5);
  expectNear(r.S_match_query, p.truth(s_true), 0.5, 0.02, 0.01);
  // Every inlier is a true correspondence: both corners within 3 px of the same surface point.
  int right = 0;
  const Sim3 S = p.truth(s_true);
  for (const auto& [a, b] : r.inliers) {
    if (q.idepth[static_cast<size_t>(a)] <= 0) continue;
    const Vec2 uv = m.camera.project(S * q.point(static_cast<size_t>(a)));
    right += (uv - m.px[static_cast<size_t>(b)]).norm() < 3.0;
  }
  EXPECT_GE(right, r.sim3_inliers * 95 / 100);
}

TEST(Sim3Verify, WorksWithDepthOnPartOfTheCornersAndExplainsMissingScale) {
  const RenderedPair& p = pair();
  const double s_true = 0.6;
  // Depth for 60 % of the corners on both sides: both PnPs run, the scale comes from the overlap.
  const Sim3VerifyResult r = verifyLoop(p.query(s_true, 0.6), p.match(0.6), Sim3VerifyOptions{}, 3);
  ASSERT_TRUE(r.accepted) << r.reason;
  expectNear(r.S_match_query, p.truth(s_true), 0.5, 0.02, 0.02);
  // No depths in the match keyframe: one PnP only and no depth pairs: the scale is unobservable.
  const Sim3VerifyResult r2 = verifyLoop(p.query(s_true), p.match(0.0), Sim3VerifyOptions{}, 3);
  EXPECT_FALSE(r2.accepted);
  EXPECT_EQ(r2.reason, "scale");
  EXPECT_GT(r2.pnp_inliers_query, 15);
  EXPECT_EQ(r2.pnp_inliers_match, 0);
  // No depths at all.
  const Sim3VerifyResult r3 = verifyLoop(p.query(s_true, 0.0), p.match(0.0), Sim3VerifyOptions{}, 3);
  EXPECT_FALSE(r3.accepted);
  EXPECT_EQ(r3.reason, "few_depths");
}

TEST(Sim3Verify, RefinementRecoversAKnownSim3With30PercentOutliers) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  PinholeCamera cam;
  cam.width = 640;
  cam.height = 480;
  cam.fx = cam.fy = 450;
  cam.cx = 319.5;
  cam.cy = 239.5;
  const Sim3 truth(so3Exp(Vec3(0.05, -0.2, 0.08)), Vec3(0.4, -0.1, 0.3), 1.7);
  std::vector<Sim3Correspondence> corr;
  std::vector<bool> is_outlier;
  while (corr.size() < 200) {
    const Vec3 Xq = cam.unproject(Vec2(U(rng) * 639, U(rng) * 479)) * (1.0 + 3.0 * U(rng));
    const Vec3 Xm = truth * Xq;
    if (Xm.z() < 0.3) continue;
    const Vec2 uv_m = cam.project(Xm);
    if (!cam.inImage(uv_m)) continue;
    Sim3Correspondence c;
    c.px_query = cam.project(Xq) + 0.5 * Vec2(N(rng), N(rng));
    c.px_match = uv_m + 0.5 * Vec2(N(rng), N(rng));
    const int kind = static_cast<int>(corr.size() % 4);  // both, both, query only, match only
    if (kind != 3) c.idepth_query = 1.0 / (Xq.z() * (1.0 + 0.01 * N(rng)));
    if (kind != 2) c.idepth_match = 1.0 / (Xm.z() * (1.0 + 0.01 * N(rng)));
    const bool outlier = U(rng) < 0.3;
    if (outlier) {  // a wrong match: another pixel and, where it has one, another depth
      c.px_match = Vec2(U(rng) * 639, U(rng) * 479);
      if (c.idepth_match > 0) c.idepth_match = 1.0 / (0.5 + 5.0 * U(rng));
    }
    corr.push_back(c);
    is_outlier.push_back(outlier);
  }
  // Start 3 degrees, 10 cm and 8 % in scale away.
  const Sim3 init = Sim3(so3Exp(Vec3(0.03, 0.03, -0.03)), Vec3(0.05, 0.05, -0.05), 1.08) * truth;
  const Sim3RefineResult r = refineSim3(cam, cam, corr, init, {});
  ASSERT_TRUE(r.ok);
  expectNear(r.S_match_query, truth, 0.1, 0.01, 0.005);
  int outliers = 0, outliers_rejected = 0, inliers = 0, inliers_kept = 0;
  for (size_t i = 0; i < corr.size(); ++i) {
    if (is_outlier[i]) { ++outliers; outliers_rejected += !r.inlier[i]; }
    else { ++inliers; inliers_kept += r.inlier[i]; }
  }
  std::printf("refine: %d outliers (%d rejected), %d inliers (%d kept), mean residual %.3f px, "
              "rot err %.4f deg, scale %.5f\n",
              outliers, outliers_rejected, inliers, inliers_kept, r.mean_residual_px,
              rotationErrorDeg(r.S_match_query, truth), r.S_match_query.scale());
  EXPECT_GT(outliers, 40);
  EXPECT_GE(outliers_rejected, outliers * 95 / 100);
  EXPECT_GE(inliers_kept, inliers * 95 / 100);
  EXPECT_LT(r.mean_residual_px, 1.3);  // 0.5 px noise on both pixels: ~0.9 px expected
  // Without the robust steps (a plain least-squares fit would be pulled away): the init is far off.
  EXPECT_GT(rotationErrorDeg(init, truth), 2.0);
}

TEST(Sim3Verify, UnrelatedViewsAreRejected) {
  // Two unrelated random textures on fronto-parallel planes at 2 m.
  PinholeCamera cam;
  cam.width = 640;
  cam.height = 480;
  cam.fx = cam.fy = 450;
  cam.cx = 319.5;
  cam.cy = 239.5;
  auto plane = [](const Vec2&) { return 0.5; };
  for (uint64_t seed : {21u, 22u, 23u}) {
    const LoopView a = makeView(test::randomScene(seed), cam, plane);
    const LoopView b = makeView(test::randomScene(seed + 100), cam, plane);
    const Sim3VerifyResult r = verifyLoop(a, b, Sim3VerifyOptions{}, 1);
    EXPECT_FALSE(r.accepted) << "seed " << seed << ": " << r.sim3_inliers << " inliers";
    EXPECT_NE(r.reason, "");
    std::printf("unrelated %llu: %s (orb %d, pnp %d/%d, inliers %d)\n", static_cast<unsigned long long>(seed),
                r.reason.c_str(), r.orb_matches, r.pnp_inliers_query, r.pnp_inliers_match, r.sim3_inliers);
    // With the early gates opened (any 5 matches, 4 PnP inliers, brute-force-like ratio), the
    // geometric stages must reject on their own.
    Sim3VerifyOptions loose;
    loose.orb.ratio = 1.0;
    loose.orb.max_distance = 80;
    loose.orientation_bins = 0;
    loose.min_orb_matches = 5;
    loose.pnp_min_inliers = 4;
    loose.min_scale_pairs = 1;
    const Sim3VerifyResult rl = verifyLoop(a, b, loose, 1);
    EXPECT_FALSE(rl.accepted) << "seed " << seed << ": " << rl.sim3_inliers << " inliers";
    std::printf("unrelated %llu, loose gates: %s (orb %d, pnp %d/%d, inliers %d)\n",
                static_cast<unsigned long long>(seed), rl.reason.c_str(), rl.orb_matches, rl.pnp_inliers_query,
                rl.pnp_inliers_match, rl.sim3_inliers);
    // ... and with the rotation and scale gates open too, the refinement's inlier count does.
    loose.max_rotation_disagreement_deg = 180;
    loose.max_scale_spread = 100;
    loose.min_scale = 1e-6;
    loose.max_scale = 1e6;
    const Sim3VerifyResult rr = verifyLoop(a, b, loose, 1);
    EXPECT_FALSE(rr.accepted) << "seed " << seed << ": " << rr.sim3_inliers << " inliers";
    EXPECT_LT(rr.sim3_inliers, 30);
    std::printf("unrelated %llu, only the final gates: %s (inliers %d, mean residual %.2f px)\n",
                static_cast<unsigned long long>(seed), rr.reason.c_str(), rr.sim3_inliers, rr.mean_residual_px);
  }
  // The room seen in opposite directions: no common surface.
  const RenderedPair& p = pair();
  const synth::Renderer ren(p.scene, *p.cam);
  const SE3 T_world_back = synth::poseFromYawPitchRoll(Vec3(0.0, 0.0, 1.3), M_PI, 0.0, 0.0);
  const cv::Mat back = ren.render(T_world_back).image;
  const LoopView vb = makeView(back, p.pinhole, [&](const Vec2& px) {
    const double z = p.depthAt(T_world_back, px);
    return z > 0 ? 1.0 / z : 0.0;
  });
  const Sim3VerifyResult r = verifyLoop(p.query(1.0), vb, Sim3VerifyOptions{}, 1);
  EXPECT_FALSE(r.accepted) << r.sim3_inliers << " inliers";
  std::printf("opposite views: %s (orb %d, pnp %d/%d, inliers %d)\n", r.reason.c_str(), r.orb_matches,
              r.pnp_inliers_query, r.pnp_inliers_match, r.sim3_inliers);
}

TEST(Sim3Verify, SameInputsAndSeedGiveBitIdenticalResults) {
  const RenderedPair& p = pair();
  const LoopView q = p.query(1.7), m = p.match();
  const Sim3VerifyResult a = verifyLoop(q, m, Sim3VerifyOptions{}, 42);
  const Sim3VerifyResult b = verifyLoop(q, m, Sim3VerifyOptions{}, 42);
  ASSERT_TRUE(a.accepted) << a.reason;
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.orb_matches, b.orb_matches);
  EXPECT_EQ(a.pnp_inliers_query, b.pnp_inliers_query);
  EXPECT_EQ(a.pnp_inliers_match, b.pnp_inliers_match);
  EXPECT_EQ(a.projection_matches, b.projection_matches);
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(std::memcmp(a.S_match_query.quat().coeffs().data(), b.S_match_query.quat().coeffs().data(), 4 * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(a.S_match_query.translation().data(), b.S_match_query.translation().data(), 3 * sizeof(double)), 0);
  EXPECT_EQ(a.scale, b.scale);
  EXPECT_EQ(a.mean_residual_px, b.mean_residual_px);
  // Another seed: another RANSAC path, the same answer up to noise.
  const Sim3VerifyResult c = verifyLoop(q, m, Sim3VerifyOptions{}, 43);
  ASSERT_TRUE(c.accepted) << c.reason;
  EXPECT_LT(rotationErrorDeg(a.S_match_query, c.S_match_query), 0.1);
  EXPECT_NEAR(a.scale, c.scale, 0.005 * a.scale);
}

TEST(Sim3Verify, BadInputIsRejectedWithoutCrashing) {
  const RenderedPair& p = pair();
  const LoopView q = p.query(1.0), m = p.match();
  LoopView empty;
  empty.camera = q.camera;
  EXPECT_EQ(verifyLoop(empty, m, {}).reason, "bad_input");
  EXPECT_EQ(verifyLoop(q, empty, {}).reason, "bad_input");
  EXPECT_EQ(verifyLoop(LoopView{}, LoopView{}, {}).reason, "bad_input");
  LoopView short_depth = q;
  short_depth.idepth.pop_back();
  EXPECT_EQ(verifyLoop(short_depth, m, {}).reason, "bad_input");
  LoopView short_angles = m;
  short_angles.angle_deg.clear();
  EXPECT_EQ(verifyLoop(q, short_angles, {}).reason, "bad_input");
  LoopView bad_cam = q;
  bad_cam.camera.fx = 0;
  EXPECT_EQ(verifyLoop(bad_cam, m, {}).reason, "bad_input");
  LoopView nan_depth = q;
  nan_depth.idepth[0] = std::nan("");
  EXPECT_EQ(verifyLoop(nan_depth, m, {}).reason, "bad_input");
  // A feature vector pointing past the descriptors is ignored by the matcher, not a crash.
  LoopView bad_index = q;
  if (!bad_index.features.empty()) bad_index.features[0].second.push_back(100000);
  EXPECT_NO_THROW(verifyLoop(bad_index, m, {}));
  // Too few corners to match.
  LoopView few = q;
  few.px.resize(5);
  few.descriptors.resize(5);
  few.angle_deg.resize(5);
  few.idepth.resize(5);
  few.features.clear();
  EXPECT_EQ(verifyLoop(few, m, {}).reason, "few_matches");
  // Refinement with nothing to refine.
  EXPECT_FALSE(refineSim3(q.camera, m.camera, {}, Sim3(), {}).ok);
  // Bad options throw InputError (the options' check()).
  Sim3VerifyOptions o;
  o.min_inliers = 0;
  EXPECT_THROW(o.check(), InputError);
  o = {};
  o.refine.huber_px = -1;
  EXPECT_THROW(verifyLoop(q, m, o), InputError);
  o = {};
  o.min_scale = 2;
  o.max_scale = 1;
  EXPECT_THROW(o.check(), InputError);
  EXPECT_NO_THROW(Sim3VerifyOptions{}.check());
}

}  // namespace
}  // namespace dsmloop
