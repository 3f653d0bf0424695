// Per-segment APE and the silent-failure count (eval/segments.h) on fabricated trajectories whose
// answers are known by construction.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "dsmloop/eval/segments.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

constexpr int64_t kMs = 1000000;

/// A camera walking a wavy path at about 5 cm a frame, turning slowly; 50 ms between frames.
Trajectory walk(size_t n) {
  Trajectory t;
  for (size_t i = 0; i < n; ++i) {
    const double u = 0.05 * static_cast<double>(i);
    const Vec3 p(u, 0.3 * std::sin(u), 0.1 * std::cos(0.7 * u));
    t.push_back(static_cast<int64_t>(i) * 50 * kMs, SE3(so3Exp(Vec3(0.02 * std::sin(u), 0.1 * u, 0.0)), p));
  }
  return t;
}

/// The trajectory seen through a similarity (as a monocular run in its own frame and scale),
/// positions jittered by sigma metres (in the reference's units).
Trajectory through(const Trajectory& ref, const Sim3& S_est_ref, double sigma, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, sigma);
  Trajectory e;
  for (size_t i = 0; i < ref.size(); ++i) {
    const SE3& T = ref.T_world_cam[i];
    const Vec3 p = T.translation() + Vec3(n(rng), n(rng), n(rng));
    e.push_back(ref.t_ns[i], SE3(S_est_ref.quat() * T.quat(), S_est_ref * p));
  }
  return e;
}

std::vector<TrackedFrame> logOf(const Trajectory& t, const std::vector<int>& seg) {
  std::vector<TrackedFrame> log;
  for (size_t i = 0; i < t.size(); ++i) log.push_back({t.t_ns[i], seg[i] >= 0, seg[i]});
  return log;
}

EvalOptions sim3() {
  EvalOptions o;
  o.align = o.correct_scale = true;
  return o;
}

TEST(TrackingLog, ReadsTheSegmentColumnAndTheOlderLayout) {
  const std::string now =
      "# frame,timestamp_s,tracked,keyframe,ref_keyframe,rmse,inlier_ratio,visible_ratio,flow_t_px,flow_rt_px,rel_gain_a,hypothesis,"
      "explained,segment\n"
      "0,1403636579.763555527,1,1,0,,,,,,,initialisation,,0\n"
      "1,1403636579.813555527,1,0,1,2.1,0.9,0.9,3.0,2.0,0.01,constant_velocity,0.95,0\n"
      "2,1403636579.863555527,0,0,-1,,,,,,,none,,\n"
      "3,1403636579.913555527,1,0,4,2.1,0.9,0.9,3.0,2.0,0.01,constant_velocity,0.95,3\n";
  const std::vector<TrackedFrame> a = parseTrackingLog(now, "t.csv");
  ASSERT_EQ(a.size(), 4u);
  EXPECT_EQ(a[0].t_ns, 1403636579763555527LL);  // exact to the nanosecond
  EXPECT_EQ(a[1].segment, 0);
  EXPECT_FALSE(a[2].posed);
  EXPECT_EQ(a[2].segment, -1);
  EXPECT_EQ(a[3].segment, 3);
  // Before the segment column: a new segment at each run of initialisation rows.
  const std::string old =
      "# frame,timestamp_s,tracked,keyframe,ref_keyframe,rmse,inlier_ratio,visible_ratio,flow_t_px,flow_rt_px,rel_gain_a,hypothesis,"
      "explained\n"
      "0,0.0,1,1,0,,,,,,,initialisation,\n"
      "1,0.1,1,0,0,,,,,,,initialisation,\n"
      "2,0.2,1,0,1,2,0.9,0.9,3,2,0.01,constant_velocity,0.9\n"
      "3,0.3,0,0,-1,,,,,,,none,\n"
      "4,0.4,1,1,2,,,,,,,initialisation,\n"
      "5,0.5,1,0,3,2,0.9,0.9,3,2,0.01,constant_velocity,0.9\n";
  const std::vector<TrackedFrame> b = parseTrackingLog(old, "old.csv");
  ASSERT_EQ(b.size(), 6u);
  EXPECT_EQ(b[0].segment, 0);
  EXPECT_EQ(b[2].segment, 0);
  EXPECT_EQ(b[3].segment, -1);
  EXPECT_EQ(b[4].segment, 1);
  EXPECT_EQ(b[5].segment, 1);
}

TEST(TrackingLog, RefusesWhatIsNotOneWithTheLine) {
  const std::string h = "# frame,timestamp_s,tracked,keyframe,ref_keyframe,rmse,inlier_ratio,visible_ratio,flow_t_px,flow_rt_px,"
                        "rel_gain_a,hypothesis,explained,segment\n";
  auto message = [](const std::string& text) {
    try {
      parseTrackingLog(text, "t.csv");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(""), "t.csv: not a dsmloop tracking log (empty, or no header)");
  EXPECT_EQ(message("1.0 0 0 0 0 0 0 1\n"), "t.csv: not a dsmloop tracking log (no '# frame,timestamp_s,tracked,...' header)");
  EXPECT_EQ(message("# a,b,c\n"), "t.csv: not a dsmloop tracking log (its header has no timestamp_s and tracked columns)");
  EXPECT_EQ(message(h + "0,x,1,0,0,,,,,,,initialisation,,0\n"), "t.csv: line 2: timestamp 'x' is not a number");
  EXPECT_EQ(message(h + "0,0.5,2,0,0,,,,,,,initialisation,,0\n"), "t.csv: line 2: tracked is '2', expected 0 or 1");
  EXPECT_EQ(message(h + "0,0.5,1,0,0,,,,,,,initialisation,,seg\n"), "t.csv: line 2: segment 'seg' is not a segment id");
  EXPECT_EQ(message(h + "0,0.5,1\n"), "t.csv: line 2: 3 fields, expected at least 14");
}

TEST(PerSegment, EachSegmentInItsOwnFrameAndScaleIsScoredOnItsOwn) {
  const Trajectory gt = walk(200);
  // Frames 0-99 in one frame and scale, 100-199 (after a "loss") in another: each exact up to
  // 1 mm of noise.
  const Trajectory a = through(gt, Sim3(Quat(so3Exp(Vec3(0.1, 0.2, 0.3))), Vec3(1, 2, 3), 0.5), 0.001, 1);
  const Trajectory b = through(gt, Sim3(Quat(so3Exp(Vec3(-0.4, 0.1, 1.0))), Vec3(-5, 0, 2), 3.0), 0.001, 2);
  Trajectory est;
  std::vector<int> seg;
  for (size_t i = 0; i < gt.size(); ++i) {
    const bool second = i >= 100;
    est.push_back(gt.t_ns[i], (second ? b : a).T_world_cam[i]);
    seg.push_back(second ? 4 : 0);
  }
  const double one_sim3 = evaluate(gt, est, sim3(), false).ape.stats.rmse;
  const PerSegmentResult ps = evaluatePerSegment(gt, est, seg, sim3());
  ASSERT_EQ(ps.segments.size(), 2u);
  EXPECT_EQ(ps.segments[0].segment, 0);
  EXPECT_EQ(ps.segments[1].segment, 4);
  for (const SegmentScore& s : ps.segments) {
    EXPECT_TRUE(s.scored);
    EXPECT_EQ(s.poses, 100u);
    EXPECT_LT(s.ape.rmse, 0.003);  // the jitter only
  }
  EXPECT_NEAR(ps.segments[0].scale, 2.0, 0.01);  // 1 / 0.5
  EXPECT_NEAR(ps.segments[1].scale, 1.0 / 3.0, 0.01);
  EXPECT_NEAR(ps.weighted_rmse, 0.5 * (ps.segments[0].ape.rmse + ps.segments[1].ape.rmse), 1e-12);
  EXPECT_GT(one_sim3, 50 * ps.weighted_rmse) << "one Sim(3) over both segments hides nothing here";
  // A segment shorter than min_poses is listed, not scored.
  seg[199] = 9;
  const PerSegmentResult ps2 = evaluatePerSegment(gt, est, seg, sim3());
  ASSERT_EQ(ps2.segments.size(), 3u);
  EXPECT_FALSE(ps2.segments[2].scored);
  EXPECT_EQ(ps2.poses_unscored, 1u);
  EXPECT_EQ(ps2.poses_scored, 199u);
  // A frozen segment (every position the same) cannot be aligned: not scored, no exception.
  for (size_t i = 100; i < 200; ++i) est.T_world_cam[i] = est.T_world_cam[100];
  for (size_t i = 100; i < 200; ++i) seg[i] = 4;
  const PerSegmentResult ps3 = evaluatePerSegment(gt, est, seg, sim3());
  EXPECT_FALSE(ps3.segments[1].scored);
  EXPECT_EQ(ps3.poses_scored, 100u);
  // Nothing scorable: one line.
  std::vector<int> tiny(est.size());
  for (size_t i = 0; i < tiny.size(); ++i) tiny[i] = static_cast<int>(i);
  EXPECT_THROW(evaluatePerSegment(gt, est, tiny, sim3()), InputError);
}

TEST(SilentFailures, AGoodRunHasNoneAndAWrongFrameIsFoundWhereItIs) {
  const Trajectory gt = walk(300);
  const Sim3 S(Quat(so3Exp(Vec3(0.3, -0.2, 0.1))), Vec3(0.5, 0, -1), 0.7);
  const Trajectory good = through(gt, S, 0.0005, 3);
  const SilentFailureResult clean = countSilentFailures(gt, good, {}, sim3());
  EXPECT_EQ(clean.checked, 299u);  // every frame but the first has one behind it
  EXPECT_TRUE(clean.failures.empty()) << clean.failures.size() << " false alarms on 0.5 mm of jitter";
  EXPECT_GT(clean.median_t, 0.0);

  // Frame 150 alone is off by 4 cm: it is wrong against the frame 10 before it, and frame 160 is
  // wrong against it; no other frame.
  Trajectory bad = good;
  bad.T_world_cam[150].translation() += S.scale() * Vec3(0.04, 0, 0);
  const SilentFailureResult one = countSilentFailures(gt, bad, {}, sim3());
  ASSERT_EQ(one.failures.size(), 2u);
  EXPECT_EQ(one.failures[0].t_ns, gt.t_ns[150]);
  EXPECT_EQ(one.failures[0].from_t_ns, gt.t_ns[140]);
  EXPECT_EQ(one.failures[1].t_ns, gt.t_ns[160]);
  EXPECT_NEAR(one.failures[0].t_err, 0.04, 0.005);
  EXPECT_NEAR(one.failures[0].path_m, pathLength([&] {
                Trajectory p;
                for (size_t i = 140; i <= 150; ++i) p.push_back(gt.t_ns[i], gt.T_world_cam[i]);
                return p;
              }()),
              1e-9);

  // A rotation of 2 degrees at frame 200 (the position right): found by the angle bound.
  Trajectory turned = good;
  turned.T_world_cam[200] = SE3(turned.T_world_cam[200].quat() * Quat(so3Exp(Vec3(0, 0.035, 0))), turned.T_world_cam[200].translation());
  const SilentFailureResult rot = countSilentFailures(gt, turned, {}, sim3());
  ASSERT_EQ(rot.failures.size(), 2u);
  EXPECT_EQ(rot.failures[0].t_ns, gt.t_ns[200]);
  EXPECT_NEAR(rot.failures[0].r_err_deg, 0.035 * 180 / M_PI, 0.05);
}

TEST(SilentFailures, AHoveringCameraIsNotFlaggedByThePathShare) {
  // 60 frames standing still (jitter only) in the middle of a walk: 5 % of a path of almost nothing
  // is below any jitter, the bound of 5 times the run's median is not.
  Trajectory gt = walk(200);
  for (size_t i = 80; i < 140; ++i) gt.T_world_cam[i] = gt.T_world_cam[80];
  for (size_t i = 140; i < 200; ++i) gt.T_world_cam[i] = walk(200).T_world_cam[i - 60];
  const Trajectory est = through(gt, Sim3(), 0.0005, 4);
  const SilentFailureResult r = countSilentFailures(gt, est, {}, sim3());
  EXPECT_TRUE(r.failures.empty()) << r.failures.size();
}

TEST(SilentFailures, ALossSplitsTheWindowAndEachSegmentHasItsOwnAlignment) {
  const Trajectory gt = walk(200);
  const Trajectory a = through(gt, Sim3(), 0.0005, 5);
  const Trajectory b = through(gt, Sim3(Quat(so3Exp(Vec3(0, 0, 1.5))), Vec3(3, 3, 3), 2.0), 0.0005, 6);
  // Frames 0-99 segment 0, 100-104 reported lost (no pose), 105-199 segment 1 in another frame.
  Trajectory est;
  std::vector<int> seg(gt.size());
  for (size_t i = 0; i < gt.size(); ++i) {
    seg[i] = i < 100 ? 0 : i < 105 ? -1 : 1;
    if (seg[i] >= 0) est.push_back(gt.t_ns[i], (seg[i] ? b : a).T_world_cam[i]);
  }
  const std::vector<TrackedFrame> log = logOf(gt, seg);
  const SilentFailureResult r = countSilentFailures(gt, est, log, sim3());
  EXPECT_TRUE(r.failures.empty()) << r.failures.size() << " (the first at " << (r.failures.empty() ? 0 : r.failures[0].t_ns) << ")";
  EXPECT_EQ(r.checked, 99u + 94u);  // the first frame of each segment has none behind it
  // Without the log the two segments are one: the jump between them is found.
  const SilentFailureResult one = countSilentFailures(gt, est, {}, sim3());
  EXPECT_FALSE(one.failures.empty());
  // A log of another run: one line.
  std::vector<TrackedFrame> other = log;
  for (TrackedFrame& f : other) f.t_ns += 20 * kMs;  // beyond the 10 ms of the association
  EXPECT_THROW(countSilentFailures(gt, est, other, sim3()), InputError);
}

TEST(SilentFailures, OptionsAreChecked) {
  SilentFailureOptions o;
  o.window = 0;
  EXPECT_THROW(o.check(), InputError);
  o = {};
  o.median_factor = 0;
  EXPECT_THROW(o.check(), InputError);
  o = {};
  o.path_share = -1;
  EXPECT_THROW(o.check(), InputError);
}

}  // namespace
}  // namespace dsmloop
