// The keyframe decision on hand-made tracking results.
#include "dsmloop/system/keyframe_rule.h"

#include <gtest/gtest.h>

using namespace dsmloop;

namespace {
constexpr double kWh = 752 + 480;

// A frame that fits its reference well and has hardly moved: no keyframe.
TrackResult calmFit() {
  TrackResult r;
  r.ok = true;
  r.rmse = 6.0;
  r.inlier_ratio = 0.97;
  r.visible_ratio = 1.0;
  r.flow_t = 2.0;
  r.flow_rt = 3.0;
  return r;
}
}  // namespace

TEST(KeyframeRule, CalmFrameWantsNoKeyframe) {
  const KeyframeDecision d = decideKeyframe(calmFit(), KeyframeOptions{}, kWh, 6.0, 0.1);
  EXPECT_FALSE(d.wanted);
  EXPECT_FALSE(d.urgent);
  EXPECT_LT(d.score, 1.0);
}

TEST(KeyframeRule, FlowWantsAKeyframeThatMayWait) {
  TrackResult r = calmFit();
  r.flow_t = r.flow_rt = 40.0;  // (44.8 + 22.4) * 40 / 1232 = 2.2: over 1 ...
  KeyframeOptions o;
  o.urgent_score = 3.0;         // ... but under the urgent score
  const KeyframeDecision d = decideKeyframe(r, o, kWh, 6.0, 0.1);
  EXPECT_TRUE(d.wanted);
  EXPECT_FALSE(d.urgent);
  EXPECT_GT(d.score, 2.0);
  o.urgent_score = 2.0;
  EXPECT_TRUE(decideKeyframe(r, o, kWh, 6.0, 0.1).urgent);
}

TEST(KeyframeRule, ResidualGrowthAndTimeWantAKeyframe) {
  TrackResult r = calmFit();
  r.rmse = 13.0;
  EXPECT_TRUE(decideKeyframe(r, KeyframeOptions{}, kWh, 6.0, 0.1).wanted);   // > 2 x 6
  EXPECT_FALSE(decideKeyframe(r, KeyframeOptions{}, kWh, 7.0, 0.1).wanted);  // < 2 x 7
  EXPECT_TRUE(decideKeyframe(calmFit(), KeyframeOptions{}, kWh, 6.0, 2.5).wanted);
}

TEST(KeyframeRule, RmseFloorKeepsInterpolationNoiseFromDoublingASmallFirstRmse) {
  // A hovering camera: the first frame against the new keyframe fits to 1.2 grey levels, a later
  // one with a tenth of a pixel of motion to 3.1 (interpolation noise), no flow.
  TrackResult r = calmFit();
  r.rmse = 3.1;
  r.flow_t = r.flow_rt = 0.1;
  KeyframeOptions dso;
  dso.rmse_floor = 0;
  EXPECT_TRUE(decideKeyframe(r, dso, kWh, 1.2, 0.5).wanted);  // > 2 x 1.2: DSO's rule
  const KeyframeOptions o;                                     // the default floor, 3
  EXPECT_DOUBLE_EQ(o.rmse_floor, 3.0);
  EXPECT_FALSE(decideKeyframe(r, o, kWh, 1.2, 0.5).wanted);   // < 2 x 3
  r.rmse = 6.5;                                              // the reference stopped explaining the frame
  EXPECT_TRUE(decideKeyframe(r, o, kWh, 1.2, 0.5).wanted);
  // Above the floor the first RMSE decides, as without it.
  r.rmse = 13.0;
  EXPECT_TRUE(decideKeyframe(r, o, kWh, 6.0, 0.1).wanted);
  EXPECT_FALSE(decideKeyframe(r, o, kWh, 7.0, 0.1).wanted);
}

TEST(KeyframeRule, PoorlyExplainedViewWantsAnUrgentKeyframe) {
  // All reference points still in view, but only 85 % of them fit (part of the scene moved).
  TrackResult r = calmFit();
  r.inlier_ratio = 0.85;
  const KeyframeDecision d = decideKeyframe(r, KeyframeOptions{}, kWh, 6.0, 0.1);
  EXPECT_TRUE(d.wanted);
  EXPECT_TRUE(d.urgent);
  KeyframeOptions off;
  off.min_visible_inliers = 0;
  EXPECT_FALSE(decideKeyframe(r, off, kWh, 6.0, 0.1).wanted);
}

TEST(KeyframeRule, PointsLeavingTheViewAreNotTheReferencesFault) {
  // Half the reference points left the image and 96 % of the rest fit: the share of the visible
  // ones decides, so this rule wants nothing (the flow rules handle a view that moved on).
  TrackResult r = calmFit();
  r.visible_ratio = 0.5;
  r.inlier_ratio = 0.48;
  KeyframeOptions o;
  o.urgent_inlier_ratio = 0.3;
  const KeyframeDecision d = decideKeyframe(r, o, kWh, 6.0, 0.1);
  EXPECT_FALSE(d.wanted);
  r.inlier_ratio = 0.40;  // 80 % of the visible ones
  EXPECT_TRUE(decideKeyframe(r, o, kWh, 6.0, 0.1).urgent);
}
