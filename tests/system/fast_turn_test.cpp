// Fast turns while the map is young (issue 18): the camera creeps along a circle in the room
// (4-8 mm a frame) while it swings its view 20-30 degrees either way once a second (up to
// 190 degrees/s, 60 px a frame). The frames between the two initial keyframes and the first
// frames after them are the hard ones: a frame there is either posed right or gets no pose
// (reported), never posed wrong. Before (616a52e): the frames between the initial keyframes were
// tracked against the second one alone and taken whatever they fitted (20 degrees: APE 0.034 m,
// 12 frames of the first 1.5 s wrong), and the first frame after the initialisation was taken
// unjudged (30 degrees: a fit at 2.8x the map's RMSE became a keyframe and the map stayed 33
// degrees off, APE 1.15 m on a 4.7 m path). Now: 0.0019 m with every frame posed; two losses
// reported and three segments, each within 1 mm. Last: a re-initialisation waits for a baseline
// that triangulates (issue 18).
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "dsmloop/eval/eval.h"
#include "dsmloop/eval/segments.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/system/runner.h"
#include "dsmloop/system/system_options.h"

namespace dsmloop {
namespace {

namespace fs = std::filesystem;

/// Camera-to-world poses at 20 Hz: on a 1.5 m circle at 1.35 m height, looking out and ahead, moving
/// at `slow` times 0.8 m/s for 2 s and then at 0.8 m/s (`outwards`: looking straight out at the
/// nearer walls); the view swings by `amp_deg` about the
/// image's vertical (and 0.3 of it about its horizontal) at 1 Hz, fading out over the third second.
Trajectory swingingStart(double amp_deg, double slow, int frames, bool outwards = false) {
  Trajectory t;
  for (int k = 0; k < frames; ++k) {
    const double s = k / 20.0;
    const double tau = s < 2 ? slow * s : 2 * slow + (s - 2);
    const double phi = 0.8 * tau / 1.5;  // angle on the circle
    const Vec3 radial(std::cos(phi), std::sin(phi), 0.0);
    const double yaw = outwards ? phi : phi + M_PI / 2 - 0.7;  // the room's circle: 50 degrees out from ahead
    const Vec3 z(std::cos(yaw), std::sin(yaw), 0.0), y(0, 0, -1), x = y.cross(z);
    Mat3 R;
    R.col(0) = x, R.col(1) = y, R.col(2) = z;
    const double fade = s < 2 ? 1.0 : std::max(0.0, 3.0 - s);
    const double w = amp_deg * M_PI / 180.0 * std::sin(2 * M_PI * s) * fade;
    const Mat3 swing = (Eigen::AngleAxisd(w, Vec3::UnitY()) * Eigen::AngleAxisd(0.3 * w, Vec3::UnitX())).toRotationMatrix();
    t.push_back(1500000000000000000LL + static_cast<int64_t>(k) * 50000000LL, SE3(R * swing, 1.5 * radial + Vec3(0, 0, 1.35)));
  }
  return t;
}

/// Camera-to-world poses at 20 Hz for a loss and a creeping restart: frames 0-49 move along the
/// room's 1.5 m circle at 0.8 m/s looking ahead and out; from frame 50 on the camera is on the far
/// side of the circle looking elsewhere, creeping 1 mm a frame until frame `creep_end`, then at
/// 0.8 m/s again (frames 50-52 are made black: the loss).
Trajectory lossThenCreep(int frames, int creep_end) {
  Trajectory t;
  double arc = 0;  // metres along the circle
  for (int k = 0; k < frames; ++k) {
    if (k == 50) arc += 0.5 * 2 * M_PI * 1.5;  // the far side of the circle
    else if (k > 0) arc += (k > 50 && k <= creep_end) ? 0.001 : 0.04;
    const double phi = arc / 1.5;
    const Vec3 radial(std::cos(phi), std::sin(phi), 0.0);
    const double yaw = phi + M_PI / 2 - (k < 50 ? 0.7 : 1.1);
    const Vec3 z(std::cos(yaw), std::sin(yaw), 0.0), y(0, 0, -1), x = y.cross(z);
    Mat3 R;
    R.col(0) = x, R.col(1) = y, R.col(2) = z;
    t.push_back(1500000000000000000LL + static_cast<int64_t>(k) * 50000000LL, SE3(R, 1.5 * radial + Vec3(0, 0, 1.35)));
  }
  return t;
}

class FastTurn : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string((fs::temp_directory_path() / ("dsmloop_fast_turn_" + std::to_string(::getpid()))).string());
    fs::remove_all(*root_);
    fs::create_directories(*root_);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
  }
  /// Renders the swinging start and runs it (deterministic mode); returns the output folder.
  static std::string renderAndRun(const std::string& name, double amp_deg, double slow, bool outwards = false) {
    const std::string traj = *root_ + "/" + name + ".tum";
    writeTrajectory(traj, swingingStart(amp_deg, slow, 160, outwards), TrajectoryFormat::Tum);
    synth::SynthOptions so;
    so.scene.name = "room";
    so.trajectory.name = traj;
    so.frames = 150;
    so.seed = 3;
    const std::string data = *root_ + "/" + name;
    synth::renderDataset(so, data);
    return run(data, name + "_out");
  }
  static std::string run(const std::string& data, const std::string& name, int retrack_young_keyframes = SystemOptions{}.retrack_young_keyframes) {
    RunConfig cfg;
    cfg.system.mapping_thread = false;
    cfg.system.vocabulary = "none";
    cfg.system.retrack_young_keyframes = retrack_young_keyframes;
    const std::string out = *root_ + "/" + name;
    runDataset(data, cfg, out, false);
    return out;
  }
  static double apeOf(const std::string& data, const std::string& est) {
    EvalOptions o;
    o.align = o.correct_scale = true;
    return evaluate(readTrajectory(data + "/groundtruth_tum.txt"), readTrajectory(est), o, false).ape.stats.rmse;
  }
  static nlohmann::json runJson(const std::string& out) {
    std::ifstream f(out + "/run.json");
    return nlohmann::json::parse(f);
  }
  static std::string* root_;
};
std::string* FastTurn::root_ = nullptr;

TEST_F(FastTurn, FramesBetweenTheInitialKeyframesArePosedRightOrNotAtAll) {
  const std::string out = renderAndRun("swing20", 20, 0.1);
  const nlohmann::json j = runJson(out);
  const std::vector<TrackedFrame> log = readTrackingLog(out + "/tracking.csv");
  size_t posed_early = 0;
  for (size_t i = 0; i < 30 && i < log.size(); ++i) posed_early += log[i].posed;
  std::printf("swing 20 deg: APE %.4f m, %zu of the first 30 frames posed, silent failures %d of %d\n", j["ape_sim3"]["rmse"].get<double>(),
              posed_early, j["silent_failures"]["failures"].get<int>(), j["silent_failures"]["checked"].get<int>());
  // No frame of the first 1.5 s is wrong without a reported loss.
  for (const auto& f : j["silent_failures"]["frames"])
    EXPECT_GT(f["t_s"].get<double>(), 1500000000.0 + 1.5) << f.dump();
  EXPECT_EQ(j["segments"].get<int>(), j["ape_per_segment"]["segments"].size());
}

TEST_F(FastTurn, AWrongFirstFitAfterTheInitialisationIsALossNotTheMap) {
  const std::string out = renderAndRun("swing30", 30, 0.2);
  const nlohmann::json j = runJson(out);
  const Trajectory gt = readTrajectory(*root_ + "/swing30/groundtruth_tum.txt");
  const double path = pathLength(gt);
  const double per_segment = j["ape_per_segment"]["weighted_rmse"].get<double>();
  std::printf("swing 30 deg: APE %.4f m, per segment %.4f m over a %.2f m path, lost %d, segments %d, silent failures %d of %d\n",
              j["ape_sim3"]["rmse"].get<double>(), per_segment, path, j["lost"].get<int>(), j["segments"].get<int>(),
              j["silent_failures"]["failures"].get<int>(), j["silent_failures"]["checked"].get<int>());
  for (const auto& f : j["silent_failures"]["frames"])
    EXPECT_GT(f["t_s"].get<double>(), 1500000000.0 + 1.5) << f.dump();
  EXPECT_LT(per_segment, 0.02 * path) << "the map must not stay broken after the turn";
}

TEST_F(FastTurn, FramesOfAYoungMapAreTrackedAgainOnceItHasGrown) {
  // Looking straight out while creeping: the frames of the first keyframes are tracked against
  // depths from a few centimetres of baseline. Tracked again once the segment has 8 keyframes,
  // the frames are as good as the keyframes; without that, several of the first 1.5 s were off
  // by 1-2 cm over 10 frames (0.3-0.5 degrees) with nothing reported.
  const std::string out = renderAndRun("creep", 20, 0.1, true);
  const std::string data = *root_ + "/creep";
  const std::string off = run(data, "creep_off", 0);
  const double kf = apeOf(data, out + "/keyframes.txt"), all = apeOf(data, out + "/trajectory.txt");
  const double all_off = apeOf(data, off + "/trajectory.txt");
  const nlohmann::json j = runJson(out), j_off = runJson(off);
  std::printf("creep: keyframes %.4f m, all frames %.4f m (not tracked again: %.4f m), silent failures %d (not tracked again: %d)\n", kf,
              all, all_off, j["silent_failures"]["failures"].get<int>(), j_off["silent_failures"]["failures"].get<int>());
  EXPECT_DOUBLE_EQ(apeOf(data, off + "/keyframes.txt"), kf) << "tracking frames again never moves a keyframe";
  EXPECT_LT(all, 1.5 * kf);
  EXPECT_LT(all, all_off);
  for (const auto& f : j["silent_failures"]["frames"])
    EXPECT_GT(f["t_s"].get<double>(), 1500000000.0 + 1.5) << f.dump();
}


TEST_F(FastTurn, ReinitialisationRefusesATwoFrameBaseline) {
  // After a loss (three blank frames, which the reader skips, and a jump to the far side of the
  // room) the camera creeps 1 mm a frame for two seconds: two frames of that are a baseline of
  // 1-2 mm at 1.5-3 m, far too short for a map. The new map must wait for a baseline that
  // triangulates (the initialiser's tests, the same as the first initialisation's: median flow,
  // median triangulation angle, no point farther than 50 baselines): at least 1 degree at 1 m,
  // 17 mm. Measured: the map restarts from frames 53 and 91 (68 mm), when the camera speeds up;
  // with those three tests made 40-50x weaker it restarted from frames 53 and 61 (7 mm) and this
  // test failed. The lost map may not be resumed from the other side of the room either.
  const std::string traj = *root_ + "/creep_restart.tum";
  const int creep_end = 90;
  writeTrajectory(traj, lossThenCreep(140, creep_end), TrajectoryFormat::Tum);
  synth::SynthOptions so;
  so.scene.name = "room";
  so.trajectory.name = traj;
  so.frames = 140;
  so.seed = 3;
  const std::string data = *root_ + "/creep_restart";
  synth::renderDataset(so, data);
  std::vector<fs::path> images;
  for (const auto& e : fs::directory_iterator(data + "/mav0/cam0/data")) images.push_back(e.path());
  std::sort(images.begin(), images.end());
  ASSERT_EQ(images.size(), 140u);
  for (int k = 50; k <= 52; ++k) cv::imwrite(images[static_cast<size_t>(k)].string(), cv::Mat(480, 752, CV_8U, cv::Scalar(0)));
  const std::string out = run(data, "creep_restart_out");
  const nlohmann::json j = runJson(out);
  const Trajectory gt = readTrajectory(data + "/groundtruth_tum.txt");
  const Trajectory kfs = readTrajectory(out + "/keyframes.txt");
  const std::vector<TrackedFrame> log = readTrackingLog(out + "/tracking.csv");
  ASSERT_EQ(log.size(), 140u);
  auto frameOf = [&](int64_t t_ns) {
    for (size_t k = 0; k < gt.size(); ++k)
      if (std::llabs(gt.t_ns[k] - t_ns) < 1000000) return static_cast<int>(k);
    return -1;
  };
  // The new segment's first two keyframes: the initialisation's pair.
  std::vector<int> after;
  for (const int64_t t : kfs.t_ns)
    if (const int k = frameOf(t); k > 52) after.push_back(k);
  std::sort(after.begin(), after.end());
  ASSERT_GE(after.size(), 2u) << "no new map after the loss";
  const double baseline = (gt.T_world_cam[static_cast<size_t>(after[1])].translation() -
                           gt.T_world_cam[static_cast<size_t>(after[0])].translation()).norm();
  int posed_creeping = 0;
  for (int k = 53; k <= creep_end; ++k) posed_creeping += log[static_cast<size_t>(k)].posed;
  std::printf("lost %d, segments %d; new map from frames %d and %d (%.1f mm apart); %d of the %d creeping frames posed, silent failures %d\n",
              j["lost"].get<int>(), j["segments"].get<int>(), after[0], after[1], 1000 * baseline, posed_creeping,
              creep_end - 52, j["silent_failures"]["failures"].get<int>());
  EXPECT_GE(j["lost"].get<int>(), 1) << "three black frames are a loss";
  EXPECT_GE(j["segments"].get<int>(), 2) << "the far side of the room is a new map, not the old one resumed";
  EXPECT_GE(baseline, 0.017) << "re-initialised from frames " << after[0] << " and " << after[1];
  EXPECT_EQ(j["silent_failures"]["failures"].get<int>(), 0) << j["silent_failures"].dump();
}

}  // namespace
}  // namespace dsmloop
