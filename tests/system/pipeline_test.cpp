// Whole pipeline on a short synthetic sequence rendered by the project's own renderer:
// the trajectory error after Sim(3) alignment is bounded, every frame after initialisation has
// a pose, and the deterministic mode gives the same trajectory bit for bit.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/system/runner.h"
#include "dsmloop/system/system.h"
#include "run_system.h"

namespace dsmloop {
namespace {

std::string tempDir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() / ("dsmloop_pipeline_" + std::to_string(::getpid()) + "_" + name);
  std::filesystem::remove_all(p);
  return p.string();
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}


/// APE RMSE of `est` against `gt` after Sim(3) alignment (evo_ape -as).
double apeSim3Of(const Trajectory& gt, const Trajectory& est) {
  EvalOptions eo;
  eo.align = true;
  eo.correct_scale = true;
  return evaluate(gt, est, eo).ape.stats.rmse;
}

/// The frame images of a rendered (EuRoC layout) dataset, in time order.
std::vector<std::filesystem::path> sortedImages(const std::string& root) {
  std::vector<std::filesystem::path> v;
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(root) / "mav0/cam0/data")) v.push_back(e.path());
  std::sort(v.begin(), v.end());
  return v;
}

/// The System run directly (deterministic mode, no place recognition) over a dataset; `feed`
/// hands each decoded frame to it (addFrame or skipFrame) or withholds it, and returns whether
/// it was added. The result: the trajectory of every frame with a pose.
struct SystemRun {
  SystemStats stats;
  Trajectory est;
  size_t fed = 0;
};
// A synthetic room with the camera on a circle (the suite's default sequence and its variants).
synth::SynthOptions roomCircle(int frames, int64_t seed) {
  synth::SynthOptions so;
  so.scene.name = "room";
  so.trajectory.name = "circle";
  so.frames = frames;
  so.seed = seed;
  return so;
}

SystemRun runSystem(const std::string& dataset, const std::function<bool(System&, const StreamFrame&)>& feed) {
  SystemOptions so;
  so.mapping_thread = false;
  so.vocabulary = "none";
  SystemRun run;
  test::runSystemOver(
      dataset, so, [](System&, const PinholeCamera&) {},
      [&](System& system, const StreamFrame& f) {
        if (feed(system, f)) ++run.fed;
      },
      [&](System& system) {
        run.stats = system.stats();
        for (const FrameRecord& r : system.frames())
          if (auto T = system.framePose(r)) run.est.push_back(r.t_ns, *T);
      });
  return run;
}

class Pipeline : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const synth::SynthOptions so = roomCircle(160, 3);
    dataset_ = new std::string(tempDir("room"));
    synth::renderDataset(so, *dataset_);
  }
  static void TearDownTestSuite() {
    std::filesystem::remove_all(*dataset_);
    delete dataset_;
  }
  static std::string* dataset_;

  static Trajectory groundTruth() { return readTrajectory(*dataset_ + "/groundtruth_tum.txt"); }
  /// A plain image folder (dsmloop's "folder" format) named `name` holding copies of `frames` in
  /// this order, with the rendered sequence's calibration.
  static std::string folderOfFrames(const std::string& name, const std::vector<std::filesystem::path>& frames) {
    namespace fs = std::filesystem;
    const std::string dir = tempDir(name);
    fs::create_directories(dir);
    for (size_t i = 0; i < frames.size(); ++i) {
      char file[32];
      std::snprintf(file, sizeof file, "%05zu.png", i);
      fs::copy_file(frames[i], fs::path(dir) / file);
    }
    fs::copy_file(*dataset_ + "/mav0/cam0/sensor.yaml", fs::path(dir) / "calib.yaml");
    return dir;
  }
  /// APE RMSE of out/trajectory.txt against the rendered ground truth after Sim(3) alignment.
  static double apeSim3(const std::string& out) { return apeSim3Of(groundTruth(), readTrajectory(out + "/trajectory.txt")); }
};
std::string* Pipeline::dataset_ = nullptr;

TEST_F(Pipeline, SyntheticRoomApeUnderOnePercentOfPath) {
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  const std::string out = tempDir("out1");
  const RunSummary s = runDataset(*dataset_, cfg, out, false);
  EXPECT_EQ(s.frames, 160u);
  EXPECT_EQ(s.lost, 0);
  // Initialisation needs a few frames of parallax; every frame from its first frame on is tracked.
  EXPECT_GE(s.frames_tracked, 150u);
  const double ape = apeSim3(out), len = pathLength(groundTruth());
  std::printf("APE rmse %.4f m over a %.2f m path (%.3f %%), %zu keyframes\n", ape, len, 100.0 * ape / len, s.keyframes);
  EXPECT_LT(ape, 0.01 * len);
  EXPECT_TRUE(std::filesystem::exists(out + "/keyframes.txt"));
  EXPECT_TRUE(std::filesystem::exists(out + "/map.ply"));
  EXPECT_TRUE(std::filesystem::exists(out + "/config.yaml"));
  const std::string run_json = readFile(out + "/run.json");
  for (const char* key : {"\"frames\"", "\"frames_tracked\"", "\"keyframes\"", "\"points\"", "\"lost\"", "\"wall_s\"",
                          "\"fps\"", "\"stages\"", "\"peak_memory_mib\"", "\"config\""})
    EXPECT_NE(run_json.find(key), std::string::npos) << key;
  // One map segment; the rendered ground truth checks every frame: none wrong without a reported loss.
  const nlohmann::json rj = nlohmann::json::parse(run_json);
  EXPECT_EQ(rj.at("segments").get<int>(), 1);
  EXPECT_EQ(rj.at("ape_per_segment").at("segments").size(), 1u);
  EXPECT_NEAR(rj.at("ape_per_segment").at("weighted_rmse").get<double>(), ape, 1e-9);
  EXPECT_EQ(s.silent_checked + 1, s.frames_tracked);
  EXPECT_EQ(s.silent_failures, 0u) << rj.at("silent_failures").dump();
  EXPECT_EQ(rj.at("silent_failures").at("failures").get<size_t>(), s.silent_failures);
  // tracking.csv: a header, then one line per frame in play order; the tracked ones and the
  // keyframes made by tracking (all but the initialisation's two) as run.json counts them.
  std::istringstream csv(readFile(out + "/tracking.csv"));
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  EXPECT_EQ(line.rfind("# frame,timestamp_s,tracked,keyframe,", 0), 0u) << line;
  size_t rows = 0, tracked = 0, keyframes = 0;
  while (std::getline(csv, line)) {
    std::vector<std::string> f;
    std::stringstream ls(line);
    for (std::string tok; std::getline(ls, tok, ',');) f.push_back(tok);
    if (!line.empty() && line.back() == ',') f.push_back("");  // an empty last field
    ASSERT_EQ(f.size(), 14u) << line;
    EXPECT_EQ(std::stoul(f[0]), rows) << "rows in play order";
    // The map segment: one for a run without a loss; none for a frame without a pose.
    EXPECT_EQ(f[13], f[2] == "1" ? "0" : "") << line;
    tracked += f[2] == "1";
    keyframes += f[3] == "1";
    if (f[2] == "1" && f[11] != "initialisation") {
      // Shares of different sets: inliers of the points in front of the camera, points in view of
      // all, inliers of the points in view (at most 1: the inliers are among them).
      const double inl = std::stod(f[6]), vis = std::stod(f[7]), expl = std::stod(f[12]);
      EXPECT_TRUE(inl >= 0 && inl <= 1.0 && vis >= 0 && vis <= 1.0) << line;
      EXPECT_TRUE(expl >= 0 && expl <= 1.0 + 1e-9) << line;
      EXPECT_GT(expl, 0.5) << "a tracked frame of the synthetic room explains most of its view: " << line;
    } else {
      EXPECT_EQ(f[12], "") << line;
    }
    ++rows;
  }
  EXPECT_EQ(rows, s.frames);
  EXPECT_EQ(tracked, s.frames_tracked);
  EXPECT_EQ(keyframes + 2, s.keyframes);
  std::filesystem::remove_all(out);
}

// Issue 18's timing rule: a mapper that is late (here made slow on purpose) must not leave the
// tracker making keyframes against an older reference. Before the rule (KeyframeOptions::
// decide_on_newest) the threaded mode made 35-50 % more keyframes than the deterministic one and
// was less accurate on the rendered EuRoC-trajectory rooms.
TEST_F(Pipeline, SlowMapperKeepsTheDeterministicModesKeyframesAndAccuracy) {
  auto run = [&](bool threaded, double delay_ms, bool decide_on_newest) {
    RunConfig cfg;
    cfg.system.mapping_thread = threaded;
    cfg.system.mapper_delay_ms = delay_ms;
    cfg.system.keyframe.decide_on_newest = decide_on_newest;
    const std::string out = tempDir(threaded ? "slow" : "det");
    const RunSummary s = runDataset(*dataset_, cfg, out, false);
    const double ape = apeSim3(out);
    std::filesystem::remove_all(out);
    EXPECT_EQ(s.lost, 0);
    return std::make_pair(ape, s.keyframes);
  };
  const auto [ape_det, kf_det] = run(false, 0, true);
  const auto [ape_slow, kf_slow] = run(true, 60, true);
  const double len = pathLength(groundTruth());
  std::printf("deterministic: APE %.4f m, %zu keyframes; threaded, mapper 60 ms late: APE %.4f m, %zu keyframes\n", ape_det,
              kf_det, ape_slow, kf_slow);
  // Measured: 74 keyframes and 0.0011 m against 76 and 0.0020 m; the older rule made 87 keyframes
  // and 0.0031 m (the same with the mapper 40 or 100 ms late).
  EXPECT_LE(static_cast<double>(kf_slow), 1.08 * static_cast<double>(kf_det));
  EXPECT_LT(ape_slow, 1.25 * ape_det + 0.0001 * len);
}

TEST_F(Pipeline, DeterministicModeIsBitForBitRepeatable) {
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.dataset.max_frames = 80;
  const std::string a = tempDir("det_a"), b = tempDir("det_b");
  runDataset(*dataset_, cfg, a, false);
  runDataset(*dataset_, cfg, b, false);
  const std::string ta = readFile(a + "/trajectory.txt"), tb = readFile(b + "/trajectory.txt");
  EXPECT_FALSE(ta.empty());
  EXPECT_EQ(ta, tb);
  EXPECT_EQ(readFile(a + "/map.ply"), readFile(b + "/map.ply"));
  std::filesystem::remove_all(a);
  std::filesystem::remove_all(b);
}

TEST_F(Pipeline, DeterministicModeIsTheSameForAnyThreadCount) {
  // The BA's and the tracing's parallel loops use fixed chunks summed in a fixed order: one
  // worker thread, two, or more threads than cores give the same trajectory and map.
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.dataset.max_frames = 80;
  std::string traj, map;
  for (int threads : {1, 2, 5}) {
    cfg.threads = threads;
    const std::string out = tempDir("threads_" + std::to_string(threads));
    runDataset(*dataset_, cfg, out, false);
    const std::string t = readFile(out + "/trajectory.txt"), m = readFile(out + "/map.ply");
    std::filesystem::remove_all(out);
    ASSERT_FALSE(t.empty());
    if (traj.empty()) {
      traj = t;
      map = m;
      continue;
    }
    EXPECT_EQ(t, traj) << threads << " threads";
    EXPECT_EQ(m, map) << threads << " threads";
  }
}

TEST_F(Pipeline, DormantKeyframesChangeNothing) {
  // Releasing the pyramids and raw images of keyframes outside every BA and rebuilding them from
  // the compressed image when they are used again must give the same trajectory as keeping them.
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.dataset.max_frames = 120;
  cfg.system.dormant_after = 0;
  const std::string keep = tempDir("keep"), release = tempDir("release");
  runDataset(*dataset_, cfg, keep, false);
  cfg.system.dormant_after = 1;
  runDataset(*dataset_, cfg, release, false);
  const std::string tk = readFile(keep + "/trajectory.txt");
  EXPECT_FALSE(tk.empty());
  EXPECT_EQ(tk, readFile(release + "/trajectory.txt"));
  const std::string jk = readFile(keep + "/run.json"), jr = readFile(release + "/run.json");
  EXPECT_NE(jk.find("\"dormant_keyframes\": 0"), std::string::npos) << "nothing is released with dormant_after 0";
  EXPECT_EQ(jr.find("\"dormant_keyframes\": 0"), std::string::npos) << "some keyframes must have been released";
  // Released: the dormant keyframes hold only their compressed image, less than the raw one.
  const auto mem = nlohmann::json::parse(jr).at("memory").at("dormant_keyframes_mib");
  EXPECT_EQ(mem.at("pyramid").get<double>(), 0.0);
  EXPECT_EQ(mem.at("image").get<double>(), 0.0);
  EXPECT_GT(mem.at("compact_image").get<double>(), 0.0);
  const double dormant = nlohmann::json::parse(jr).at("dormant_keyframes").get<double>();
  EXPECT_LT(mem.at("compact_image").get<double>() / dormant, 0.8 * 752 * 480 / (1024.0 * 1024.0)) << "compressed below the raw image";
  std::filesystem::remove_all(keep);
  std::filesystem::remove_all(release);
}

TEST_F(Pipeline, FramesBeforeALateInitialisationGetPoses) {
  // 25 copies of the first frame (a camera that stands still), then the moving sequence. The
  // initialiser gives up on the static part and restarts (max_frames 8); once it succeeds, the
  // frames of the failed attempts are tracked backwards from the first keyframe. Every frame has a
  // pose, and the static ones are all at the same place.
  namespace fs = std::filesystem;
  const std::vector<fs::path> imgs = sortedImages(*dataset_);
  ASSERT_GE(imgs.size(), 80u);
  std::vector<fs::path> frames(25, imgs[0]);
  frames.insert(frames.end(), imgs.begin() + 1, imgs.begin() + 80);
  const std::string dir = folderOfFrames("static_start", frames);
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.system.init.max_frames = 8;
  const std::string out = tempDir("static_start_out");
  const RunSummary s = runDataset(dir, cfg, out, false);
  EXPECT_EQ(s.frames, 104u);
  EXPECT_EQ(s.frames_tracked, s.frames);
  EXPECT_TRUE(s.initialised);
  EXPECT_EQ(s.init_failure, InitFailure::None) << toString(s.init_failure);
  EXPECT_EQ(readFile(out + "/run.json").find("initialisation_failure"), std::string::npos);
  const Trajectory est = readTrajectory(out + "/trajectory.txt");
  ASSERT_EQ(est.size(), 104u);
  const double len = pathLength(est);
  ASSERT_GT(len, 0.0);
  double spread = 0;
  for (size_t i = 1; i < 25; ++i)  // frames 0-24 are the static copies
    spread = std::max(spread, (est.T_world_cam[i].translation() - est.T_world_cam[0].translation()).norm());
  std::printf("static frames within %.5f of each other, path %.3f (map units)\n", spread, len);
  EXPECT_LT(spread, 0.01 * len);
  fs::remove_all(dir);
  fs::remove_all(out);
}

// A camera that never moves (30 copies of one frame): no map is made up, and the run says why.
TEST_F(Pipeline, StaticCameraIsNotInitialisedAndTheRunSaysWhy) {
  namespace fs = std::filesystem;
  const std::vector<fs::path> imgs = sortedImages(*dataset_);
  ASSERT_FALSE(imgs.empty());
  const std::string dir = folderOfFrames("static_only", std::vector<fs::path>(30, imgs[0]));
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.system.init.max_frames = 8;
  const std::string out = tempDir("static_only_out");
  const RunSummary s = runDataset(dir, cfg, out, false);
  std::printf("static camera: %zu of %zu frames tracked, initialised %d: %s\n", s.frames_tracked, s.frames, s.initialised,
              toString(s.init_failure));
  EXPECT_EQ(s.frames_tracked, 0u);
  EXPECT_FALSE(s.initialised);
  EXPECT_EQ(s.init_failure, InitFailure::NotEnoughParallax) << toString(s.init_failure);
  const std::string json = readFile(out + "/run.json");
  EXPECT_NE(json.find("\"initialisation_failure\": \"not enough parallax\""), std::string::npos);
  EXPECT_NE(json.find("\"initialised_at_end\": false"), std::string::npos);
  fs::remove_all(dir);
  fs::remove_all(out);
}

TEST_F(Pipeline, ReversedSequenceIsTracked) {
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  cfg.dataset.reverse = true;
  const std::string out = tempDir("rev");
  const RunSummary s = runDataset(*dataset_, cfg, out, false);
  EXPECT_GE(s.frames_tracked, 150u);
  EXPECT_LT(apeSim3(out), 0.01 * pathLength(groundTruth()));
  std::filesystem::remove_all(out);
}

// A sequence with ten frames in the middle replaced (uniform grey: a covered lens), or the
// frames after that gap replaced by another scene (another room: a "kidnapped" camera).
std::string coveredCopy(const std::string& source, const std::string& name, const std::string& after_gap_from = "") {
  namespace fs = std::filesystem;
  const std::string ds = tempDir(name);
  fs::copy(source, ds, fs::copy_options::recursive);
  const std::vector<fs::path> own = sortedImages(ds);
  // A hand over the lens: dark, with sensor noise (not a blank frame, which the stream skips).
  cv::RNG rng(7);
  for (size_t k = 70; k < 80; ++k) {
    cv::Mat covered(480, 752, CV_8U);
    rng.fill(covered, cv::RNG::NORMAL, 40, 3);
    cv::imwrite(own[k].string(), covered);
  }
  if (!after_gap_from.empty()) {
    const std::vector<fs::path> other = sortedImages(after_gap_from);
    for (size_t k = 80; k < own.size() && k < other.size(); ++k) fs::copy_file(other[k], own[k], fs::copy_options::overwrite_existing);
  }
  return ds;
}

// The covered lens: tracking reports the loss, gives the covered frames no pose, and the frames
// after the gap fit the old map again (relocalised): one trajectory, good to 1 % of its path.
TEST_F(Pipeline, TrackingLossIsReportedAndTheMapResumed) {
  namespace fs = std::filesystem;
  const std::string ds = coveredCopy(*dataset_, "covered");
  std::vector<int64_t> covered;
  const std::vector<fs::path> images = sortedImages(ds);
  for (size_t k = 70; k < 80; ++k) covered.push_back(std::stoll(images[k].stem().string()));
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  const std::string out = tempDir("covered_out");
  const RunSummary s = runDataset(ds, cfg, out, false);
  std::printf("covered lens: lost %d, relocalised %d, %zu of %zu frames tracked, %zu keyframes\n", s.lost,
              s.relocalisations, s.frames_tracked, s.frames, s.keyframes);
  EXPECT_GE(s.lost, 1);
  EXPECT_EQ(s.relocalisations, s.lost);
  EXPECT_TRUE(s.initialised);
  EXPECT_EQ(s.init_failure, InitFailure::None) << toString(s.init_failure);
  EXPECT_NE(readFile(out + "/run.json").find("\"relocalisations\": 1"), std::string::npos);
  const Trajectory est = readTrajectory(out + "/trajectory.txt");
  for (int64_t t : covered)
    EXPECT_EQ(std::count(est.t_ns.begin(), est.t_ns.end(), t), 0) << "a pose for the covered frame " << t;
  size_t before = 0, after = 0;
  for (int64_t t : est.t_ns) {
    if (t < covered.front()) ++before;
    if (t > covered.back()) ++after;
  }
  EXPECT_GE(before, 60u);
  EXPECT_GE(after, 75u);
  const double ape = apeSim3(out), len = pathLength(groundTruth());
  std::printf("covered lens: APE %.4f m over %.2f m, one trajectory\n", ape, len);
  EXPECT_LT(ape, 0.01 * len);
  fs::remove_all(ds);
  fs::remove_all(out);
}

// The kidnapped camera: after the gap the images show another room. Nothing there fits the old
// map: no relocalisation, a new segment starts (new initialisation), and the frames are tracked.
TEST_F(Pipeline, KidnappedCameraIsNotRelocalisedIntoTheOldMap) {
  namespace fs = std::filesystem;
  const synth::SynthOptions so = roomCircle(160, 11);  // other textures and details
  const std::string other = tempDir("other_room");
  synth::renderDataset(so, other);
  const std::string ds = coveredCopy(*dataset_, "kidnapped", other);
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  const std::string out = tempDir("kidnapped_out");
  const RunSummary s = runDataset(ds, cfg, out, false);
  std::printf("kidnapped: lost %d, relocalised %d, %zu of %zu frames tracked\n", s.lost, s.relocalisations, s.frames_tracked,
              s.frames);
  EXPECT_GE(s.lost, 1);
  EXPECT_EQ(s.relocalisations, 0);
  EXPECT_GE(s.frames_tracked, 130u);
  fs::remove_all(ds);
  fs::remove_all(other);
  fs::remove_all(out);
}

// A realistic sequence (response with gamma 1.8, vignetting, auto-exposure with exposure times,
// noise) run with the default configuration applies its photometric calibration: the frames
// reach tracking as float irradiance (corners and the initialiser get an 8-bit copy), and the
// trajectory is as good as the plain sequence's bound. `photometric: false` leaves it unapplied.
TEST(PipelinePhotometric, CalibratedIrradianceIsTrackedByDefault) {
  namespace fs = std::filesystem;
  synth::SynthOptions so = roomCircle(120, 5);
  so.realism.gamma = 1.8;
  so.realism.vignetting = 0.35;
  so.realism.auto_exposure = true;
  so.realism.noise_sigma = 1.0;
  const std::string ds = tempDir("photometric");
  synth::renderDataset(so, ds);
  RunConfig cfg;
  cfg.system.mapping_thread = false;
  const std::string out = tempDir("photometric_out");
  const RunSummary s = runDataset(ds, cfg, out, false);
  const Trajectory gt = readTrajectory(ds + "/groundtruth_tum.txt");
  const double ape = apeSim3Of(gt, readTrajectory(out + "/trajectory.txt")), len = pathLength(gt);
  std::printf("photometric: %zu of %zu frames, APE %.4f m over %.2f m\n", s.frames_tracked, s.frames, ape, len);
  EXPECT_GE(s.frames_tracked, 110u);
  EXPECT_LT(ape, 0.01 * len);
  EXPECT_NE(readFile(out + "/run.json").find("\"photometric_applied\": true"), std::string::npos);
  // Off on request: the 8-bit images as they are.
  RunConfig off = cfg;
  off.photometric = false;
  const std::string out_off = tempDir("photometric_off");
  const RunSummary s_off = runDataset(ds, off, out_off, false);
  EXPECT_GE(s_off.frames_tracked, 1u);
  EXPECT_NE(readFile(out_off + "/run.json").find("\"photometric_applied\": false"), std::string::npos);
  fs::remove_all(ds);
  fs::remove_all(out);
  fs::remove_all(out_off);
}

// Frames dropped as --realtime drops them (System::skipFrame): after three dropped frames the
// constant-velocity guess must cover four frames of motion. Every frame that is fed is tracked,
// with no loss, and the poses stay within 1 % of the path.
TEST_F(Pipeline, DroppedFramesAreBridgedByTheMotionModel) {
  const SystemRun run = runSystem(*dataset_, [](System& system, const StreamFrame& f) {
    // From frame 30 on, of every 7 frames the last 3 are dropped.
    if (f.index >= 30 && f.index % 7 >= 4) {
      system.skipFrame(f.index, f.t_ns);
      return false;
    }
    system.addFrame(f.index, f.t_ns, f.image);
    return true;
  });
  std::printf("dropped frames: %d fed frames tracked of %zu, lost %d\n", run.stats.frames_tracked, run.fed, run.stats.lost);
  EXPECT_EQ(run.stats.lost, 0);
  EXPECT_GE(static_cast<size_t>(run.stats.frames_tracked) + 4, run.fed);  // all but the initialisation's first few
  const Trajectory gt = groundTruth();
  const double ape = apeSim3Of(gt, run.est);
  std::printf("dropped frames: APE %.4f m over %.2f m\n", ape, pathLength(gt));
  EXPECT_LT(ape, 0.01 * pathLength(gt));
}

// Frames that vanish before the system sees them (consecutive indices, 3 of every 7 frames
// missing from frame 30 on): the camera seems to jerk ahead by four frames' motion. The
// constant-velocity guesses fall short; a fit far worse than the recent frames' must lead to
// larger motion guesses (or a reported loss), not to a pose tracked wrong.
TEST_F(Pipeline, CameraJerksAreTrackedNotSilentlyWrong) {
  size_t next_index = 0;
  const SystemRun run = runSystem(*dataset_, [&](System& system, const StreamFrame& f) {
    if (f.index >= 30 && f.index % 7 >= 4) return false;
    system.addFrame(next_index++, f.t_ns, f.image);
    return true;
  });
  const Trajectory gt = groundTruth();
  const double ape = apeSim3Of(gt, run.est);
  std::printf("jerks: %d of %zu frames tracked, lost %d, APE %.4f m over %.2f m\n", run.stats.frames_tracked, run.fed,
              run.stats.lost, ape, pathLength(gt));
  EXPECT_LT(ape, 0.01 * pathLength(gt));
  EXPECT_GE(static_cast<size_t>(run.stats.frames_tracked) + 10, run.fed);
}

}  // namespace
}  // namespace dsmloop
