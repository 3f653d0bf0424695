// dsmloop's evaluation against evo on evo's own test trajectories (../shared/data/reference/evo).
// The expected figures were computed by evo 1.x (evo_ape/evo_rpe's ape() and rpe() functions) with
// tests/eval/evo_reference.py, which documents each case; they are not dsmloop's output. For KITTI
// files the script gives evo the nearest rotations of the files' rounded matrices, as dsmloop reads
// them (see kitti_ortho there), except in the case marked plain_evo.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"

namespace dsmloop {
namespace {

struct EvoCase {
  const char* name;
  const char* ref;
  const char* est;
  bool rpe;
  const char* relation;
  bool align, scale, origin;
  int n_to_align, delta;
  bool all_pairs;
  // evo's figures
  size_t count;
  double rmse, mean, median, std, min, max;
  double delta_x = 0.0;   ///< > 0: RPE pair distance in delta_unit instead of frames
  bool from_ref = false;   ///< pair distance measured on the reference
  const char* unit = "f";  ///< delta_unit for delta_x: m, d or r
  const char* plane = "";  ///< project_to_plane
};

// clang-format off
const EvoCase kCases[] = {
  {"fr1_orb_kf_sim3", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", false, "trans_part", true, true, false, -1, 1, false,
   32, 0.009754581898685104, 0.00821869858881662, 0.007909070259951205, 0.005254032881924017, 0.0018768480970276496, 0.02792400173407602},
  {"fr1_orb_kf_sim3_rpe", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt", true, "trans_part", true, true, false, -1, 1, false,
   31, 0.013834917845973996, 0.012058275165477084, 0.011141858767568104, 0.0067825475920548, 0.0017835316098133995, 0.030228647349587277},
  {"fr1_rgbdslam_se3", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", false, "trans_part", true, false, false, -1, 1, false,
   785, 0.013470088849733686, 0.012024498709110232, 0.011183186775061124, 0.006070809205890603, 0.0009550461813177855, 0.03475954589500919},
  {"fr1_rgbdslam_se3_angle", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", false, "angle_deg", true, false, false, -1, 1, false,
   785, 2.0576996020154494, 2.024695481920097, 2.0008410866935957, 0.3670638331773984, 0.7419583981755096, 3.6395908313084044},
  {"fr1_rgbdslam_none", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", false, "trans_part", false, false, false, -1, 1, false,
   785, 0.020079418378506592, 0.01806251843069654, 0.016517756173282164, 0.008770887660884508, 0.0012561023047507462, 0.04328943388403233},
  {"fr1_rgbdslam_origin_full", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", false, "full", false, false, true, -1, 1, false,
   785, 0.02580742553106301, 0.024111265504449805, 0.022917312577282772, 0.00920163508922691, 4.0549138059460914e-16, 0.057355841542732676},
  {"fr1_rgbdslam_rpe_deg_d5_all", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", true, "angle_deg", true, false, false, -1, 5, true,
   780, 0.5695175379943074, 0.49326239359479196, 0.4449537600040164, 0.28467953412255315, 0.0303729584209328, 1.8790279453711907},
  {"fr2_orb_scale_only", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", false, "trans_part", false, true, false, -1, 1, false,
   2174, 3.1700195696465587, 2.9467694241698927, 2.5941267286451284, 1.1685777820580003, 1.4641391607646315, 5.058363113266097},
  {"fr2_orb_sim3_n100", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", false, "trans_part", true, true, false, 100, 1, false,
   2174, 0.04370275175371514, 0.035913529392596996, 0.032352081608891095, 0.024902789350069274, 0.0007626252848985638, 0.08847913886139398},
  {"fr2_orb_kf_sim3_rotpart", "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt", false, "rot_part", true, true, false, -1, 1, false,
   118, 0.02219081662257636, 0.021335585736036663, 0.021129237285241003, 0.006101239519723855, 0.004857584375369667, 0.033881497515696225},
  {"kitti_orb_sim3", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", false, "trans_part", true, true, false, -1, 1, false,
   4541, 0.9377090736114021, 0.8726926319693074, 0.8446910134862976, 0.34308290082666193, 0.17951466688000844, 2.6934998636134546},
  {"kitti_orb_rpe_100m_plain_evo", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true, "trans_part", true, true, false, -1, 1, false,
   36, 1.1071813998773028, 0.9753257786517318, 0.8701839876214182, 0.5240136236126473, 0.13415402920838987, 2.658951182273257, 100.0, false, "m"},
  {"kitti_sptam_se3", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", false, "trans_part", true, false, false, -1, 1, false,
   4541, 3.7384879075826114, 3.4909766330848684, 3.6425846417432637, 1.3376748418045579, 0.6947873474062779, 7.768977406571301},
  {"kitti_sptam_rpe_d10", "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt", true, "trans_part", true, false, false, -1, 10, false,
   454, 0.23794212633320325, 0.1903841901483657, 0.1665753814777291, 0.1427246146448362, 0.010374845875143819, 1.3940424603991797},
  {"v102_sim3", "V102_groundtruth.csv", "V102.txt", false, "trans_part", true, true, false, -1, 1, false,
   798, 0.08384138804295288, 0.0748410847826337, 0.07194517866622582, 0.03779140613324193, 0.007000290579426618, 0.22665179238277222},
  {"v102_sim3_rpe_rad", "V102_groundtruth.csv", "V102.txt", true, "angle_rad", true, true, false, -1, 1, false,
   797, 0.006241569587237648, 0.0015686251502681399, 0.0005764828193764827, 0.006041242094989754, 5.354227936179266e-05, 0.08620451632265395},
  {"kitti_orb_rpe_100m", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true, "trans_part", true, true, false, -1, 1, false,
   36, 1.1071811484779495, 0.9753259089046293, 0.8701849751661406, 0.5240128499992246, 0.1341559565857515, 2.6589479036391737, 100.0, false, "m"},
  {"kitti_orb_rpe_100m_ref_deg", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true, "angle_deg", true, true, false, -1, 1, false,
   36, 0.776595470955172, 0.6457369448849124, 0.484022198517278, 0.4314212831082689, 0.14827781877886434, 1.8068616572645033, 100.0, true, "m"},
  {"fr1_rgbdslam_rpe_10cm_all", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", true, "trans_part", true, false, false, -1, 1, true,
   728, 0.013291982122954692, 0.011531665966548489, 0.010487808708041136, 0.006610406098939341, 0.00037822826434926116, 0.04433832445132771, 0.1, false, "m"},
  {"fr1_rgbdslam_se3_xy_deg", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", false, "angle_deg", true, false, false, -1, 1, false,
   785, 1.2660055112013249, 1.2305883736231262, 1.2074507354083095, 0.2973587212370216, 0.20716891287192934, 2.49926455136371, 0.0, false, "f", "xy"},
  {"kitti_orb_sim3_xz", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", false, "trans_part", true, true, false, -1, 1, false,
   4541, 0.7567935168060613, 0.6698571777181812, 0.6146659692641491, 0.3521757920969575, 0.013711658489606293, 2.6695178755766906, 0.0, false, "f", "xz"},
  {"kitti_orb_sim3_xz_rpe_deg", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true, "angle_deg", true, true, false, -1, 1, false,
   4540, 0.09848461410457121, 0.03272953547627282, 0.015873602212508026, 0.09288701051726073, 2.2922278059532043e-05, 2.1802568143865657, 0.0, false, "f", "xz"},
  {"kitti_orb_rpe_10deg", "KITTI_00_gt.txt", "KITTI_00_ORB.txt", true, "trans_part", true, true, false, -1, 1, false,
   316, 0.28577234324344825, 0.18535156797307312, 0.09210591880378874, 0.21751006508383572, 0.007551598595310547, 2.0451290858069058, 10.0, false, "d"},
  {"fr1_rgbdslam_rpe_100mrad_all_ref", "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt", true, "angle_deg", true, false, false, -1, 1, true,
   32178, 0.869412934463886, 0.7642569342296099, 0.6889854351752135, 0.4144758003732703, 0.009659445872201671, 3.0389541914884863, 0.1, true, "r"},
  {"fr2_orb_rpe_50cm_all_ref", "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt", true, "trans_part", true, true, false, -1, 1, true,
   1981, 0.009058099357348179, 0.008416627849658081, 0.008207821631050003, 0.0033480650543189073, 0.00024369258108985286, 0.021789638314770095, 0.5, true, "m"},
};
// clang-format on

class EvoAgreement : public ::testing::TestWithParam<EvoCase> {};

TEST_P(EvoAgreement, SameStatistics) {
  const EvoCase& c = GetParam();
  const std::string dir = std::string(DSMLOOP_SHARED_DATA) + "/reference/evo";
  if (!std::filesystem::exists(dir + "/" + c.ref)) GTEST_SKIP() << "shared data absent: " << dir;
  TrajectoryReadOptions read;
  read.allow_duplicate_timestamps = true;  // V102.txt repeats one stamp; evo accepts it
  const Trajectory ref = readTrajectory(dir + "/" + c.ref, TrajectoryFormat::Auto, read);
  const Trajectory est = readTrajectory(dir + "/" + c.est, TrajectoryFormat::Auto, read);
  EvalOptions o;
  o.pose_relation = c.relation;
  o.align = c.align;
  o.correct_scale = c.scale;
  o.align_origin = c.origin;
  o.n_to_align = c.n_to_align;
  o.delta = c.delta_x > 0 ? c.delta_x : c.delta;
  o.delta_unit = c.delta_x > 0 ? c.unit : "f";
  o.pairs_from_reference = c.from_ref;
  o.project_to_plane = c.plane;
  o.all_pairs = c.all_pairs;
  const EvalResult r = evaluate(ref, est, o);
  const MetricResult& m = c.rpe ? r.rpe : r.ape;
  ASSERT_EQ(m.stats.count, c.count);
  // Differences come only from floating-point order, except against plain evo on KITTI: its
  // ground truth has 7 digits, so its matrices are off orthonormal by up to 3e-7, which evo keeps
  // and dsmloop rounds to the nearest rotation; over 100 m pairs that moves RPE by ~3e-6 m.
  const bool plain = std::string(c.name).find("plain_evo") != std::string::npos;
  const double abs_tol = plain ? 1e-5 : 1e-9, rel_tol = plain ? 1e-5 : 1e-7;
  const auto near = [abs_tol, rel_tol](double got, double want) {
    return std::abs(got - want) <= abs_tol + rel_tol * std::abs(want);
  };
  EXPECT_PRED2(near, m.stats.rmse, c.rmse);
  EXPECT_PRED2(near, m.stats.mean, c.mean);
  EXPECT_PRED2(near, m.stats.median, c.median);
  EXPECT_PRED2(near, m.stats.std, c.std);
  EXPECT_PRED2(near, m.stats.min, c.min);
  EXPECT_PRED2(near, m.stats.max, c.max);
}

INSTANTIATE_TEST_SUITE_P(Evo, EvoAgreement, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<EvoCase>& i) { return std::string(i.param.name); });

}  // namespace
}  // namespace dsmloop
