// Localisation in a saved map (RunConfig::load_map, System::loadMap): a first session over a
// rendered room saves its map; a second session over the same room, started elsewhere on the
// trajectory and at other timestamps, is placed in that map by a loop to it and ends in the first
// map's frame: its APE against the ground truth, with the first run's alignment for both, within
// 1 % of its path. With localise_only the loaded keyframes come out bit for bit as they were
// loaded; the deterministic mode stays reproducible with a loaded map. A session in another room is never placed (no false localisation), and a map that does
// not fit is one InputError.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "dsmloop/eval/eval.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/system/runner.h"
#include "dsmloop/util/error.h"

namespace dsmloop {
namespace {

namespace fs = std::filesystem;

/// Saves the map at the end of a run (as `dsmloop run --save-map`).
class SaveMap final : public RunObserver {
 public:
  explicit SaveMap(std::string path) : path_(std::move(path)) {}
  void finished(System& system) override { writeMapFile(path_, system); }

 private:
  std::string path_;
};

/// At the end of a run: whether keyframes 0..n-1 of the map equal the file's, field by field.
class CompareLoaded final : public RunObserver {
 public:
  explicit CompareLoaded(const MapFile& file) : file_(file) {}
  void finished(System& system) override {
    const Map& map = system.map();
    for (size_t i = 0; i < file_.keyframes.size(); ++i) {
      const Keyframe& a = *file_.keyframes[i];
      const Keyframe& b = map.keyframe(i);
      if (a.T_world_cam.matrix() != b.T_world_cam.matrix()) ++pose_changes;
      if (a.points.size() != b.points.size()) {
        ++point_changes;
        continue;
      }
      for (size_t p = 0; p < a.points.size(); ++p)
        if (a.points[p].idepth != b.points[p].idepth || a.points[p].u != b.points[p].u || a.points[p].v != b.points[p].v) ++point_changes;
    }
  }
  int pose_changes = 0, point_changes = 0;

 private:
  const MapFile& file_;
};

class Localisation : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (fs::temp_directory_path() / ("dsmloop_localisation_" + std::to_string(::getpid()))).string();
    fs::remove_all(root_);
    synth::SynthOptions a;
    a.scene.name = "room";
    a.trajectory.name = "circle";
    a.frames = 240;  // 12 s: a whole lap (11.8 s)
    a.seed = 3;
    a.camera.distortion.clear();
    gt_a_ = synth::renderDataset(a, root_ + "/a").ground_truth;
    // The second session: the same room, started 5 s further on the circle, other timestamps.
    synth::SynthOptions b = a;
    b.frames = 200;
    b.trajectory.start_s = 5.0;
    b.start_time_ns = 1600000000000000000;
    gt_b_ = synth::renderDataset(b, root_ + "/b").ground_truth;
    SaveMap save(root_ + "/a.map");
    runDataset(root_ + "/a", config(), root_ + "/run_a", false, &save);
    // The first session's alignment to the ground truth: used for both sessions.
    EvalOptions eo;
    eo.align = true;
    eo.correct_scale = true;
    const EvalResult ea = evaluate(gt_a_, readTrajectory(root_ + "/run_a/trajectory.txt"), eo);
    S_gt_est_ = ea.alignment.S_ref_est;
    ape_a_ = ea.ape.stats.rmse;
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static RunConfig config() {
    RunConfig cfg;
    cfg.system.mapping_thread = false;
    return cfg;
  }
  /// RMSE of a second-session trajectory against its ground truth after the first session's
  /// alignment (no alignment of its own), and the ground truth's path length.
  static std::pair<double, double> apeInFirstFrame(const std::string& out) {
    const Trajectory est = readTrajectory(out + "/trajectory.txt");
    EvalOptions eo;
    eo.align = false;
    eo.correct_scale = false;
    Trajectory moved;
    for (size_t i = 0; i < est.size(); ++i) {
      const Sim3 S = S_gt_est_ * Sim3(est.T_world_cam[i]);
      moved.push_back(est.t_ns[i], S.se3());
    }
    return {evaluate(gt_b_, moved, eo, false).ape.stats.rmse, pathLength(gt_b_)};
  }
  static inline std::string root_;
  static inline Trajectory gt_a_, gt_b_;
  static inline Sim3 S_gt_est_;
  static inline double ape_a_ = 0;
};

TEST_F(Localisation, SecondSessionEndsInTheFirstMapsFrame) {
  RunConfig cfg = config();
  cfg.load_map = root_ + "/a.map";
  SaveMap save(root_ + "/ab.map");
  const RunSummary s = runDataset(root_ + "/b", cfg, root_ + "/run_b", false, &save);
  const auto [ape, path] = apeInFirstFrame(root_ + "/run_b");
  std::printf("first session APE %.4f m; second: APE in the first's frame %.4f m over %.2f m (%.3f %%), localised after %zu frames "
              "(%.2f s), %zu of %zu frames in the map's frame\n",
              ape_a_, ape, path, 100 * ape / path, s.first_localised_frames, s.first_localised_seq_s, s.frames_in_map_frame,
              s.frames_tracked);
  const MapFile a = readMapFile(root_ + "/a.map");
  EXPECT_EQ(s.map_keyframes, static_cast<int>(a.keyframes.size()));
  ASSERT_TRUE(s.localised);
  EXPECT_LT(s.first_localised_frames, 60u);  // within the first 3 s
  EXPECT_EQ(s.frames_tracked, s.frames);
  EXPECT_EQ(s.frames_in_map_frame, s.frames_tracked);
  EXPECT_LT(ape, 0.01 * path);
  // One map of both sessions: the first's keyframes (poses as loaded), then the second's.
  const MapFile ab = readMapFile(root_ + "/ab.map");
  EXPECT_EQ(ab.keyframes.size(), s.keyframes);
  EXPECT_GT(ab.keyframes.size(), a.keyframes.size());
  for (size_t i = 0; i < a.keyframes.size(); ++i) EXPECT_EQ(ab.keyframes[i]->T_world_cam.matrix(), a.keyframes[i]->T_world_cam.matrix()) << i;
  EXPECT_GE(ab.loops.size(), a.loops.size() + 1);
  EXPECT_EQ(ab.database.size(), ab.keyframes.size());
}

TEST_F(Localisation, LocaliseOnlyLeavesTheMapAsItWas) {
  RunConfig cfg = config();
  cfg.load_map = root_ + "/a.map";
  cfg.localise_only = true;
  const MapFile a = readMapFile(root_ + "/a.map");
  CompareLoaded compare(a);
  const RunSummary s = runDataset(root_ + "/b", cfg, root_ + "/run_b_only", false, &compare);
  const auto [ape, path] = apeInFirstFrame(root_ + "/run_b_only");
  std::printf("localise only: APE in the first's frame %.4f m over %.2f m (%.3f %%), localised after %zu frames\n", ape, path, 100 * ape / path,
              s.first_localised_frames);
  ASSERT_TRUE(s.localised);
  EXPECT_EQ(s.frames_in_map_frame, s.frames_tracked);
  EXPECT_LT(ape, 0.01 * path);
  EXPECT_EQ(compare.pose_changes, 0);
  EXPECT_EQ(compare.point_changes, 0);
}

TEST_F(Localisation, DeterministicWithALoadedMap) {
  RunConfig cfg = config();
  cfg.load_map = root_ + "/a.map";
  cfg.dataset.max_frames = 80;
  runDataset(root_ + "/b", cfg, root_ + "/det1", false);
  runDataset(root_ + "/b", cfg, root_ + "/det2", false);
  const Trajectory t1 = readTrajectory(root_ + "/det1/trajectory.txt"), t2 = readTrajectory(root_ + "/det2/trajectory.txt");
  ASSERT_EQ(t1.size(), t2.size());
  ASSERT_GT(t1.size(), 0u);
  for (size_t i = 0; i < t1.size(); ++i) EXPECT_EQ(t1.T_world_cam[i].matrix(), t2.T_world_cam[i].matrix()) << i;
}

TEST_F(Localisation, AnotherRoomIsNeverTakenForTheMap) {
  // Other textures and scene details (seed 4): the map's place is not there.
  synth::SynthOptions c;
  c.scene.name = "room";
  c.trajectory.name = "circle";
  c.frames = 120;
  c.seed = 4;
  c.camera.distortion.clear();
  c.trajectory.start_s = 5.0;
  synth::renderDataset(c, root_ + "/c");
  RunConfig cfg = config();
  cfg.load_map = root_ + "/a.map";
  const RunSummary s = runDataset(root_ + "/c", cfg, root_ + "/run_c", false);
  EXPECT_FALSE(s.localised);
  EXPECT_EQ(s.frames_in_map_frame, 0u);
  EXPECT_GT(s.frames_tracked, 100u);  // tracked all the same, in a frame of its own
}

TEST_F(Localisation, AMapThatDoesNotFitIsOneError) {
  RunConfig cfg = config();
  cfg.load_map = root_ + "/a.map";
  cfg.system.vocabulary = "none";
  try {
    runDataset(root_ + "/b", cfg, root_ + "/run_novocab", false);
    ADD_FAILURE() << "no error without a vocabulary";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("place recognition"), std::string::npos) << e.what();
  }
  cfg.system.vocabulary = "";
  cfg.system.loop.enabled = false;
  try {
    runDataset(root_ + "/b", cfg, root_ + "/run_noloop", false);
    ADD_FAILURE() << "no error with loops off";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("loop closure"), std::string::npos) << e.what();
  }
  // Another image size than the camera's.
  MapFile m = readMapFile(root_ + "/a.map");
  PinholeCamera small = m.camera;
  small.width /= 2;
  small.height /= 2;
  System system(small, config().system);
  Vocabulary vocabulary = Vocabulary::load(findDefaultVocabulary());
  system.setVocabulary(&vocabulary);
  try {
    system.loadMap(std::move(m), false, "a.map");
    ADD_FAILURE() << "no error for another camera size";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("the map's camera is 752x480"), std::string::npos) << e.what();
  }
  RunConfig bad;
  bad.localise_only = true;
  EXPECT_THROW(bad.check(), InputError);
}

}  // namespace
}  // namespace dsmloop
