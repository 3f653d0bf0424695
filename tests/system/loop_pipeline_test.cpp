// Loop closure through the whole pipeline: a rendered loop (the room, two passes over the start)
// made to drift on purpose (focal lengths 1 % wrong in the calibration, self-calibration off).
// With loops on, the revisit is found, verified and accepted, and the trajectory's error falls
// below the odometry's; the deterministic mode stays reproducible bit for bit with loops on.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/loop/loop_io.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/system/runner.h"

namespace dsmloop {
namespace {

namespace fs = std::filesystem;

std::string readText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class LoopPipeline : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (fs::temp_directory_path() / ("dsmloop_loop_pipeline_" + std::to_string(::getpid()))).string();
    fs::remove_all(root_);
    synth::SynthOptions so;
    so.scene.name = "room";
    so.trajectory.name = "circle";
    so.frames = 320;  // 16 s: one lap (11.8 s) and a third
    so.seed = 3;
    so.camera.distortion.clear();
    const synth::SynthResult r = synth::renderDataset(so, root_ + "/data");
    gt_ = r.ground_truth;
    // The drift: the calibration's focal lengths 1 % too long.
    const std::string sensor = root_ + "/data/mav0/cam0/sensor.yaml";
    std::string y = readText(sensor);
    std::smatch m;
    const std::regex re("intrinsics: \\[([^,]+), ([^,]+),");
    ASSERT_TRUE(std::regex_search(y, m, re));
    const double fx = std::stod(m[1]) * 1.01, fy = std::stod(m[2]) * 1.01;
    y = std::regex_replace(y, re, "intrinsics: [" + std::to_string(fx) + ", " + std::to_string(fy) + ",",
                           std::regex_constants::format_first_only);
    std::ofstream(sensor) << y;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static RunConfig config(bool loop) {
    RunConfig cfg;
    cfg.system.mapping_thread = false;
    cfg.system.ba.focal_prior = 0;
    cfg.system.loop.enabled = loop;
    // No reuse of old keyframes before a loop has corrected them: with DSM's reuse (the default,
    // loop.reuse_recent -1) the drifted first lap breaks the tracker before the revisit on this
    // sequence (0.90 m with loops off and on alike; the broken map's loops are rejected, none is
    // accepted: docs/BENCHMARKS.md), and there is no drifting map left for a loop to correct.
    cfg.system.loop.reuse_recent = 0;
    return cfg;
  }
  static double ape(const std::string& out) {
    EvalOptions eo;
    eo.align = true;
    eo.correct_scale = true;
    return evaluate(gt_, readTrajectory(out + "/trajectory.txt"), eo).ape.stats.rmse;
  }
  static inline std::string root_;
  static inline Trajectory gt_;
};

TEST_F(LoopPipeline, AcceptsTheRevisitAndLowersTheError) {
  runDataset(root_ + "/data", config(false), root_ + "/off", false);
  runDataset(root_ + "/data", config(true), root_ + "/on", false);
  const double off = ape(root_ + "/off"), on = ape(root_ + "/on");
  const auto loops = readAcceptedLoops(root_ + "/on/loops.csv");
  std::printf("APE loop off %.4f m, on %.4f m, %zu loops accepted\n", off, on, loops.size());
  ASSERT_GE(loops.size(), 1u);
  // Every accepted loop joins the second pass to the first: the matched keyframe is from the
  // first lap, about one lap (11.8 s) earlier.
  for (const auto& [tq, tm] : loops) EXPECT_GT((tq - tm) * 1e-9, 8.0);
  EXPECT_LT(on, 0.7 * off);
  EXPECT_FALSE(fs::exists(root_ + "/off/loops.csv"));  // loops off: no loop outputs
}

TEST_F(LoopPipeline, DeterministicWithLoopsOn) {
  runDataset(root_ + "/data", config(true), root_ + "/a", false);
  runDataset(root_ + "/data", config(true), root_ + "/b", false);
  EXPECT_EQ(readText(root_ + "/a/trajectory.txt"), readText(root_ + "/b/trajectory.txt"));
  EXPECT_EQ(readText(root_ + "/a/loops.csv"), readText(root_ + "/b/loops.csv"));
}

// The same sequence in the threaded mode, as `dsmloop run` runs by default: the mapping thread
// and the loop closer's own thread, the corrections applied while the tracker goes on. The
// schedule varies from run to run, so only what every schedule must give is checked; this is
// also the loop thread's test for ThreadSanitizer (scripts/sanitize.sh tsan).
TEST_F(LoopPipeline, ThreadedModeAcceptsTheRevisitToo) {
  RunConfig cfg = config(true);
  cfg.system.mapping_thread = true;
  const RunSummary s = runDataset(root_ + "/data", cfg, root_ + "/threaded", false);
  const auto loops = readAcceptedLoops(root_ + "/threaded/loops.csv");
  std::printf("threaded: APE %.4f m, %zu of %zu frames tracked, %zu loops accepted\n", ape(root_ + "/threaded"),
              s.frames_tracked, s.frames, loops.size());
  EXPECT_EQ(s.lost, 0);
  EXPECT_GE(s.frames_tracked, s.frames - 20);
  ASSERT_GE(loops.size(), 1u);
  for (const auto& [tq, tm] : loops) EXPECT_GT((tq - tm) * 1e-9, 8.0);
}

}  // namespace
}  // namespace dsmloop
