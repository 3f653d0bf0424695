// `dsmloop run --save-map`: the map file of a real run holds what the run's other outputs say
// (keyframes and their poses, points, loops); `--load-map` of it places the same sequence in it;
// a bad file or combination is one line.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_runner.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/system/map_file.h"

namespace {
namespace fs = std::filesystem;
using dsmloop::testing::runDsmloop;
using dsmloop::testing::slurpFile;

TEST(MapCli, SavedMapMatchesTheRunsOutputs) {
  const fs::path dir = fs::temp_directory_path() / ("dsmloop_map_cli_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  ASSERT_EQ(runDsmloop("synth --scene room --trajectory circle --frames 90 --seed 6 --pinhole --out " + (dir / "seq").string()).code, 0);
  const auto run = runDsmloop("run " + (dir / "seq").string() + " --out " + (dir / "out").string() + " --no-progress --save-map " +
                              (dir / "room.map").string());
  ASSERT_EQ(run.code, 0) << run.out;
  EXPECT_NE(run.out.find("map saved: "), std::string::npos) << run.out;
  const dsmloop::MapFile m = dsmloop::readMapFile((dir / "room.map").string());
  const nlohmann::json rj = nlohmann::json::parse(slurpFile(dir / "out" / "run.json"));
  ASSERT_EQ(m.keyframes.size(), rj["keyframes"].get<size_t>());
  size_t points = 0;
  for (const auto& k : m.keyframes) points += k->points.size();
  EXPECT_EQ(points, rj["points"].get<size_t>());
  EXPECT_EQ(m.loops.size(), rj["loops"]["accepted"].get<size_t>());
  EXPECT_NE(m.vocabulary_fingerprint, 0u);  // the shipped vocabulary: the database is in the file
  EXPECT_EQ(m.database.size(), m.keyframes.size());
  EXPECT_EQ(m.camera.width, rj["camera"]["refined"]["width"].get<int>());
  EXPECT_DOUBLE_EQ(m.camera.fx, rj["camera"]["refined"]["fx"].get<double>());
  // Keyframe poses as keyframes.txt has them (TUM, sorted by time; 9 significant digits there).
  const dsmloop::Trajectory kfs = dsmloop::readTrajectory((dir / "out" / "keyframes.txt").string());
  ASSERT_EQ(kfs.size(), m.keyframes.size());
  for (size_t i = 0; i < kfs.size(); ++i) {
    EXPECT_EQ(kfs.t_ns[i], m.keyframes[i]->t_ns);
    EXPECT_LT((kfs.T_world_cam[i].translation() - m.keyframes[i]->T_world_cam.translation()).norm(), 1e-6) << i;
  }
  // `dsmloop view` shows a map file as it shows a run's folder.
  const auto view = runDsmloop("view " + (dir / "room.map").string() + " --html " + (dir / "map.html").string(), false);
  ASSERT_EQ(view.code, 0) << view.err;
  const std::string expect = "view: " + std::to_string(points) + " points, " + std::to_string(m.keyframes.size()) + " keyframes";
  EXPECT_NE(view.err.find(expect), std::string::npos) << view.err << "\nexpected: " << expect;
  EXPECT_TRUE(fs::exists(dir / "map.html"));
  // A file that is not a map file: one line, exit 2.
  const auto bad = runDsmloop("view " + (dir / "out" / "run.json").string() + " --html " + (dir / "bad.html").string(), false);
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("not a dsmloop map file"), std::string::npos) << bad.err;

  // The same sequence again, in the saved map: placed in it, every frame in the map's frame.
  const auto again = runDsmloop("run " + (dir / "seq").string() + " --out " + (dir / "again").string() + " --no-progress --load-map " +
                                (dir / "room.map").string());
  ASSERT_EQ(again.code, 0) << again.out << again.err;
  EXPECT_NE(again.out.find("localised in the map (" + std::to_string(m.keyframes.size()) + " keyframes)"), std::string::npos) << again.out;
  const nlohmann::json aj = nlohmann::json::parse(slurpFile(dir / "again" / "run.json"));
  EXPECT_TRUE(aj["localisation"]["localised"].get<bool>());
  EXPECT_EQ(aj["localisation"]["frames_in_map_frame"].get<size_t>(), aj["frames_tracked"].get<size_t>());
  EXPECT_EQ(aj["localisation"]["map_keyframes"].get<size_t>(), m.keyframes.size());
  EXPECT_GT(aj["keyframes"].get<size_t>(), m.keyframes.size());  // the loaded keyframes, then this session's
  EXPECT_NE(slurpFile(dir / "again" / "config.yaml").find("load_map: "), std::string::npos);

  // Bad combinations and files: one line each, exit 2, before any work.
  const std::string seq = "run " + (dir / "seq").string() + " --no-progress --out " + (dir / "bad").string();
  const struct {
    std::string args, message;
  } cases[] = {
      {" --localise-only", "needs a map to localise in"},
      {" --load-map " + (dir / "room.map").string() + " --localise-only --save-map " + (dir / "x.map").string(), "no new map to save"},
      {" --load-map " + (dir / "out" / "run.json").string(), "not a dsmloop map file"},
      {" --load-map " + (dir / "none.map").string(), "none.map"},
      {" --load-map " + (dir / "room.map").string() + " --vocab none", "place recognition"},
      {" --load-map " + (dir / "room.map").string() + " --loop off", "loop closure"},
  };
  for (const auto& c : cases) {
    const auto r = runDsmloop(seq + c.args, false);
    EXPECT_EQ(r.code, 2) << c.args << "\n" << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << "\n" << r.err;
  }
  EXPECT_FALSE(fs::exists(dir / "x.map"));
  fs::remove_all(dir);
}

}  // namespace
