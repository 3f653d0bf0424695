#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "dsmloop/eval/eval.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

constexpr int64_t kMs = 1000000;

SE3 randomPose(std::mt19937& rng, double t_sigma = 1.0) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vec6 xi;
  for (int k = 0; k < 6; ++k) xi[k] = n(rng);
  xi.head<3>() *= t_sigma;
  return SE3::exp(xi);
}

/// A wavy 3D path with a rotating camera, one pose every dt_ms.
Trajectory wavyPath(size_t n, int64_t t0_ms, int64_t dt_ms) {
  Trajectory t;
  for (size_t i = 0; i < n; ++i) {
    const double u = 0.1 * static_cast<double>(i);
    const Vec3 p(std::cos(u) * 2.0, std::sin(1.3 * u), 0.3 * u);
    const Vec3 w(0.1 * std::sin(u), 0.2 * u, 0.05);
    t.push_back((t0_ms + static_cast<int64_t>(i) * dt_ms) * kMs, SE3(so3Exp(w), p));
  }
  return t;
}

TEST(Stats, MatchHandComputedValues) {
  const ErrorStats s = errorStats({3.0, 1.0, 4.0, 1.0, 5.0, 9.0});
  EXPECT_EQ(s.count, 6u);
  EXPECT_DOUBLE_EQ(s.min, 1.0);
  EXPECT_DOUBLE_EQ(s.max, 9.0);
  EXPECT_DOUBLE_EQ(s.mean, 23.0 / 6.0);
  EXPECT_DOUBLE_EQ(s.median, 3.5);  // even count: mean of the middle two
  EXPECT_DOUBLE_EQ(s.sse, 9 + 1 + 16 + 1 + 25 + 81);
  EXPECT_DOUBLE_EQ(s.rmse, std::sqrt(133.0 / 6.0));
  // population standard deviation (numpy's default ddof = 0)
  const double m = 23.0 / 6.0;
  double v = 0;
  for (double e : {3.0, 1.0, 4.0, 1.0, 5.0, 9.0}) v += (e - m) * (e - m);
  EXPECT_DOUBLE_EQ(s.std, std::sqrt(v / 6.0));
  EXPECT_DOUBLE_EQ(errorStats({2.0, 7.0, 1.0}).median, 2.0);
  EXPECT_THROW(errorStats({}), std::invalid_argument);
}

TEST(Associate, NearestWithinMaxDiffFromTheShorterTrajectory) {
  constexpr int64_t kS = 1000000000;
  Trajectory ref, est;
  for (int64_t t : {0, 10, 20, 30, 40, 50}) ref.push_back(t * kS, SE3());
  // est is shorter: each est stamp looks for its nearest ref stamp
  for (int64_t t : {4, 16, 25, 38, 70}) est.push_back(t * kS, SE3());
  const Association a = associate(ref, est, 5.0, 0.0);
  // 4 -> 0 (4 s), 16 -> 20 (4 s), 25 -> 20 (exact tie 20/30: the earlier one), 38 -> 40, 70 -> none
  EXPECT_EQ(a.est_idx, (std::vector<size_t>{0, 1, 2, 3}));
  EXPECT_EQ(a.ref_idx, (std::vector<size_t>{0, 2, 2, 4}));  // a ref pose may be used twice
  const Association tight = associate(ref, est, 3.5, 0.0);
  EXPECT_EQ(tight.size(), 1u);  // only 38 -> 40 (2 s) is within 3.5 s
}

TEST(Associate, DecimalTiesAreDecidedByTheDoublesAsInEvo) {
  // 0.025 s is exactly between 0.02 and 0.03, but as doubles |0.03 - 0.025| < |0.02 - 0.025|:
  // numpy (and so evo) picks 0.03; so does dsmloop.
  Trajectory ref, est;
  for (int64_t t : {0, 10, 20, 30, 40, 50}) ref.push_back(t * kMs, SE3());
  est.push_back(25 * kMs, SE3());
  const Association a = associate(ref, est, 0.01, 0.0);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a.ref_idx[0], 3u);
}

TEST(Associate, UnorderedTrajectoriesAreScannedLikeEvo) {
  Trajectory ref, est;
  for (int64_t t : {30, 0, 20, 10, 20}) ref.push_back(t * kMs, SE3());  // built in code, unordered
  for (int64_t t : {21, 2}) est.push_back(t * kMs, SE3());
  const Association a = associate(ref, est, 0.005, 0.0);
  EXPECT_EQ(a.est_idx, (std::vector<size_t>{0, 1}));
  EXPECT_EQ(a.ref_idx, (std::vector<size_t>{2, 1}));  // 21 -> the first 20, 2 -> 0
}

TEST(Associate, RepeatedStampsUseTheFirst) {
  Trajectory ref, est;
  for (int64_t t : {0, 10, 10, 20}) ref.push_back(t * kMs, SE3(Quat::Identity(), Vec3(static_cast<double>(t), 0, 0)));
  est.push_back(11 * kMs, SE3());
  const Association a = associate(ref, est, 0.01, 0.0);
  ASSERT_EQ(a.size(), 1u);
  EXPECT_EQ(a.ref_idx[0], 1u);
}

TEST(Associate, LongerEstimateLooksUpFromTheReference) {
  Trajectory ref, est;
  for (int64_t t : {10, 30}) ref.push_back(t * kMs, SE3());
  for (int64_t t : {0, 9, 12, 28, 31, 33}) est.push_back(t * kMs, SE3());
  const Association a = associate(ref, est, 0.01, 0.0);
  EXPECT_EQ(a.ref_idx, (std::vector<size_t>{0, 1}));
  EXPECT_EQ(a.est_idx, (std::vector<size_t>{1, 4}));
}

TEST(Associate, OffsetIsAddedToTheEstimate) {
  Trajectory ref, est;
  for (int i = 0; i < 5; ++i) ref.push_back((1000 + 100 * i) * kMs, SE3());
  for (int i = 0; i < 5; ++i) est.push_back((100 * i) * kMs, SE3());
  EXPECT_THROW(associate(ref, est, 0.01, 0.0), InputError);
  const Association a = associate(ref, est, 0.01, 1.0);
  EXPECT_EQ(a.size(), 5u);
  for (size_t k = 0; k < a.size(); ++k) EXPECT_EQ(a.ref_idx[k], a.est_idx[k]);
  // the same with the estimate longer (offset applied on the other side)
  est.push_back(500 * kMs, SE3());
  const Association b = associate(ref, est, 0.01, 1.0);
  EXPECT_EQ(b.ref_idx, (std::vector<size_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(b.est_idx, (std::vector<size_t>{0, 1, 2, 3, 4}));
}

TEST(Associate, ByIndexNeedsEqualLengths) {
  Trajectory ref = wavyPath(5, 0, 100), est = wavyPath(5, 0, 100);
  ref.by_index = true;
  EXPECT_EQ(associate(ref, est, 0.01, 0.0).size(), 5u);
  est.push_back(999 * kMs, SE3());
  EXPECT_THROW(associate(ref, est, 0.01, 0.0), InputError);
}

TEST(EvoSeconds, NearestDoubleOfTheDecimal) {
  EXPECT_EQ(evoSeconds(1305031102175304000), 1305031102.175304);
  EXPECT_EQ(evoSeconds(-1500000000), -1.5);
  EXPECT_EQ(evoSeconds(0), 0.0);
}

TEST(Align, Sim3RecoversAKnownSimilarity) {
  std::mt19937 rng(7);
  const Trajectory ref = wavyPath(60, 0, 50);
  const Sim3 S_est_ref(so3Exp(Vec3(0.3, -1.2, 2.0)), Vec3(4, -2, 1), 0.37);
  Trajectory est;
  for (size_t i = 0; i < ref.size(); ++i) {
    const SE3& T = ref.T_world_cam[i];
    est.push_back(ref.t_ns[i] + 3 * kMs, SE3(S_est_ref.quat() * T.quat(), S_est_ref * T.translation()));
  }
  EvalOptions o;
  o.align = true;
  o.correct_scale = true;
  const EvalResult r = evaluate(ref, est, o);
  EXPECT_EQ(r.association.size(), ref.size());
  EXPECT_NEAR(r.alignment.S_ref_est.scale(), 1.0 / 0.37, 1e-9);
  EXPECT_LT(r.ape.stats.max, 1e-9);
  EXPECT_LT(r.rpe.stats.max, 1e-9);
  // SE(3) alignment cannot absorb the scale
  o.correct_scale = false;
  EXPECT_GT(evaluate(ref, est, o).ape.stats.rmse, 0.1);
  // the rotation errors vanish too once aligned
  o.correct_scale = true;
  o.pose_relation = "angle_deg";
  EXPECT_LT(evaluate(ref, est, o).ape.stats.max, 1e-6);
}

TEST(Align, ScaleOnlyKeepsRotationsAndOriginAlignZeroesTheFirstError) {
  const Trajectory ref = wavyPath(40, 0, 50);
  Trajectory est = ref;
  for (SE3& T : est.T_world_cam) T.translation() *= 2.5;
  EvalOptions o;
  o.correct_scale = true;  // without align: scale only
  const EvalResult r = evaluate(ref, est, o);
  EXPECT_NEAR(r.alignment.S_ref_est.scale(), 0.4, 1e-9);
  EXPECT_LT(r.ape.stats.max, 1e-9);
  EXPECT_TRUE(r.alignment.S_ref_est.quat().isApprox(Quat::Identity()));

  std::mt19937 rng(3);
  Trajectory est2 = ref;
  const SE3 X = randomPose(rng);
  for (SE3& T : est2.T_world_cam) T = X * T;
  EvalOptions oo;
  oo.align_origin = true;
  oo.pose_relation = "full";
  const EvalResult r2 = evaluate(ref, est2, oo);
  EXPECT_LT(r2.ape.errors.front(), 1e-12);
  EXPECT_LT(r2.ape.stats.max, 1e-9);  // a rigid offset is undone entirely by the first pose
}

TEST(Align, NToAlignUsesOnlyTheFirstPairs) {
  const Trajectory ref = wavyPath(50, 0, 50);
  Trajectory est = ref;
  for (size_t i = 25; i < est.size(); ++i) est.T_world_cam[i].translation() += Vec3(1, 0, 0);  // later drift
  EvalOptions o;
  o.align = true;
  o.n_to_align = 25;
  const EvalResult r = evaluate(ref, est, o);
  EXPECT_LT(r.ape.errors[10], 1e-9);  // the first 25 fit exactly
  EXPECT_NEAR(r.ape.errors[40], 1.0, 1e-9);
  EXPECT_NE(alignmentTitle(o).find("aligned poses: 25"), std::string::npos);
}

TEST(Rpe, InvariantToRigidAlignmentAndCountsPairs) {
  std::mt19937 rng(11);
  const Trajectory ref = wavyPath(31, 0, 50);
  Trajectory est = ref;
  std::normal_distribution<double> n(0.0, 0.01);
  for (SE3& T : est.T_world_cam) T = T * SE3::exp((Vec6() << n(rng), n(rng), n(rng), n(rng), n(rng), n(rng)).finished());
  const SE3 X = randomPose(rng);
  Trajectory moved = est;
  for (SE3& T : moved.T_world_cam) T = X * T;
  const MetricResult a = computeRpe(ref, est, PoseRelation::TransPart, 3, false);
  const MetricResult b = computeRpe(ref, moved, PoseRelation::TransPart, 3, false);
  ASSERT_EQ(a.errors.size(), 10u);  // pairs (0,3), (3,6), ..., (27,30)
  for (size_t i = 0; i < a.errors.size(); ++i) EXPECT_NEAR(a.errors[i], b.errors[i], 1e-12);
  EXPECT_EQ(computeRpe(ref, est, PoseRelation::TransPart, 3, true).errors.size(), 28u);
  EXPECT_THROW(computeRpe(ref, est, PoseRelation::TransPart, 31, false), InputError);
}

TEST(Rpe, PairsByTravelledPath) {
  Trajectory line;
  for (int i = 0; i < 12; ++i) line.push_back(i * 100 * kMs, SE3(Quat::Identity(), Vec3(i, 0, 0)));
  // consecutive: the path restarts at each pose where it reaches delta: 3, 6, 9 for 2.5 m steps of 1 m
  EXPECT_EQ(rpePairsByPath(line, 2.5, 0.0, false), (IndexPairs{{3, 6}, {6, 9}}));
  // all pairs: for every i the j nearest to delta; 3 m is exact
  const IndexPairs all = rpePairsByPath(line, 3.0, 0.3, true);
  ASSERT_EQ(all.size(), 9u);
  for (size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i], (std::pair<size_t, size_t>{i, i + 3}));
  // 2.5 m lies between two poses (0.5 m off), beyond a 0.25 m tolerance: no pairs
  EXPECT_TRUE(rpePairsByPath(line, 2.5, 0.25, true).empty());
  // a pause (repeated position) keeps the first of the equal candidates
  Trajectory pause = line;
  pause.T_world_cam[4] = pause.T_world_cam[3];
  for (size_t i = 5; i < pause.size(); ++i) pause.T_world_cam[i].translation().x() -= 1.0;
  const IndexPairs p = rpePairsByPath(pause, 3.0, 0.1, true);
  ASSERT_FALSE(p.empty());
  EXPECT_EQ(p[0], (std::pair<size_t, size_t>{0, 3}));  // path 3 m at j = 3 and j = 4: the first
  EXPECT_EQ(rpePairsByFrames(7, 2, false), (IndexPairs{{0, 2}, {2, 4}, {4, 6}}));
  EXPECT_EQ(rpePairsByFrames(4, 2, true), (IndexPairs{{0, 2}, {1, 3}}));

  EvalOptions o;
  o.delta = 2.5;
  EXPECT_THROW(o.check(), InputError);  // frames must be an integer
  o.delta_unit = "m";
  o.check();
  o.delta_unit = "s";
  EXPECT_THROW(o.check(), InputError);
}

TEST(Rpe, PairsByRotationAngle) {
  Trajectory turn;
  for (int i = 0; i < 10; ++i) turn.push_back(i * 100 * kMs, SE3(so3Exp(Vec3(0, 0, 0.1 * i)), Vec3(i, 0, 0)));
  // consecutive: 0.1 rad per step accumulates to >= 0.25 rad after 3 steps, then restarts
  EXPECT_EQ(rpePairsByAngle(turn, 0.25, 0.0, false), (IndexPairs{{0, 3}, {3, 6}, {6, 9}}));
  // all pairs: the direct angle between i and j is 0.1 (j - i); within 0.3 +- 0.03 only j = i + 3
  const IndexPairs all = rpePairsByAngle(turn, 0.3, 0.03, true);
  ASSERT_EQ(all.size(), 7u);
  for (size_t i = 0; i < all.size(); ++i) EXPECT_EQ(all[i], (std::pair<size_t, size_t>{i, i + 3}));
  EvalOptions o;
  o.delta_unit = "d";
  o.delta = 190;
  EXPECT_THROW(o.check(), InputError);  // an angle between two rotations is at most 180 degrees
  o.delta = 10;
  o.check();
}

TEST(PoseError, Relations) {
  const SE3 E(so3Exp(Vec3(0, 0, 0.5)), Vec3(3, 4, 0));
  EXPECT_DOUBLE_EQ(poseError(E, PoseRelation::TransPart), 5.0);
  EXPECT_NEAR(poseError(E, PoseRelation::AngleRad), 0.5, 1e-12);
  EXPECT_NEAR(poseError(E, PoseRelation::AngleDeg), 0.5 * 180.0 / M_PI, 1e-10);
  // |R - I|_F for a rotation by a: sqrt(2 * (2 - 2 cos a)) = 2 sqrt(2) sin(a / 2)
  EXPECT_NEAR(poseError(E, PoseRelation::RotPart), 2.0 * std::sqrt(2.0) * std::sin(0.25), 1e-12);
  EXPECT_NEAR(poseError(E, PoseRelation::Full), std::hypot(poseError(E, PoseRelation::RotPart), 5.0), 1e-12);
  EXPECT_THROW(parsePoseRelation("translation"), InputError);
}

TEST(EvalOptions, CheckRejectsBadValues) {
  EvalOptions o;
  o.check();
  o.delta = 0;
  EXPECT_THROW(o.check(), InputError);
  o = EvalOptions{};
  o.max_diff_s = -1;
  EXPECT_THROW(o.check(), InputError);
  o = EvalOptions{};
  o.align = o.align_origin = true;
  EXPECT_THROW(o.check(), InputError);
  o = EvalOptions{};
  o.n_to_align = 0;
  EXPECT_THROW(o.check(), InputError);
  o = EvalOptions{};
  o.pose_relation = "bogus";
  EXPECT_THROW(o.check(), InputError);
}

TEST(Align, CoincidentEstimateWithScaleIsAnInputError) {
  const Trajectory ref = wavyPath(10, 0, 50);
  Trajectory est = ref;
  for (SE3& T : est.T_world_cam) T.translation().setZero();
  EvalOptions o;
  o.align = o.correct_scale = true;
  EXPECT_THROW(evaluate(ref, est, o), InputError);
}

}  // namespace
}  // namespace dsmloop
