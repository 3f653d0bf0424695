#pragma once
// What the viewer shows (`dsmloop view OUT_DIR`, docs/view.md): the map points, the keyframes, the
// trajectory, the ground truth aligned to it, the accepted loop edges and the window, read from the
// files `dsmloop run` writes (map.ply, keyframes.txt, trajectory.txt, loops.csv, run.json), and the
// JSON the page draws (sceneToJson). A live run fills the same struct from the system.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "dsmloop/io/camera.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/mapping/map.h"

namespace dsmloop::view {

struct ViewScene {
  std::string title;                ///< shown in the page's corner (the dataset's path)
  PinholeCamera camera;             ///< the frusta's shape; width 0 when unknown (a 4:3 default is drawn)
  std::vector<Eigen::Vector3f> points;  ///< map points in the world (map) frame
  std::vector<uint8_t> grey;        ///< one grey value per point
  Trajectory keyframes;             ///< T_world_cam of every keyframe (in the order of the map's ids when known)
  Trajectory trajectory;            ///< every tracked frame
  Trajectory ground_truth;          ///< the dataset's, aligned onto the trajectory (Sim(3)); empty when none
  std::string ground_truth_note;    ///< where it came from, or why there is none
  std::vector<std::pair<int, int>> loops;  ///< accepted loop edges as indices into `keyframes`
  std::vector<int> window;          ///< indices into `keyframes` of the keyframes in the window
  std::vector<int> covisible;       ///< ... of the newest keyframe's covisible ones (DSM's LMCW: old keyframes in its BA)
  std::vector<Eigen::Vector3f> tracked;  ///< a live run's latest frame: the points it was tracked against that are in its view (world)
  std::optional<SE3> current;       ///< a live run's latest frame pose
  int64_t frame_index = -1;         ///< a live run's frames processed so far (-1: a finished run)
  bool finished = true;             ///< false while a live run goes on
};

struct ViewLoadOptions {
  std::string ground_truth;   ///< a trajectory file or dataset folder; empty: the dataset in run.json, if it is there
  int camera = -1;            ///< the dataset camera for the ground truth; -1: as run.json's config says
  size_t max_points = 3000000;  ///< points beyond are thinned evenly (the page stays responsive)
};

/// Reads a `dsmloop run` output folder. keyframes.txt is required; every other file is optional
/// (a missing one leaves its part empty). Throws InputError naming the file for a file that is
/// there but cannot be read, and for a folder without keyframes.txt.
ViewScene loadViewScene(const std::string& out_dir, const ViewLoadOptions& options = {});

/// Appends a keyframe's points to the scene: in the world through the keyframe's pose and the
/// map's camera, grey from the pattern's centre (as map.ply has them).
void appendKeyframePoints(const Keyframe& keyframe, const PinholeCamera& camera, ViewScene& scene);

/// Keeps at most max_points of the scene's points (0: all), every k-th, evenly over the map.
void thinPoints(ViewScene& scene, size_t max_points);

/// Reads a map file (`dsmloop run --save-map`): its points, keyframes, the loop edges; no
/// trajectory, window or ground truth. Throws InputError naming the file.
ViewScene loadMapFileScene(const std::string& path, const ViewLoadOptions& options = {});

/// A folder: loadViewScene; a file: loadMapFileScene.
ViewScene loadSceneFrom(const std::string& path, const ViewLoadOptions& options = {});

/// Reads the points of an ASCII PLY file with float x, y, z and (optional) uchar red, green, blue
/// vertex properties, as `dsmloop run` writes map.ply. Throws InputError naming the file.
void readPlyPoints(const std::string& path, std::vector<Eigen::Vector3f>& points, std::vector<uint8_t>& grey);

/// Accepted loop edges of a loops.csv as pairs of keyframe timestamps (query, match).
std::vector<std::pair<int64_t, int64_t>> readAcceptedLoops(const std::string& path);

/// Aligns gt onto est with Sim(3) (Umeyama over the pairs associated by time) and returns the whole
/// ground truth moved into est's frame. Throws InputError when fewer than 3 poses associate.
Trajectory alignGroundTruthTo(const Trajectory& gt, const Trajectory& est);

/// The page's scene (format "dsmloop-view", version 1): arrays of numbers as base64 of little-endian
/// float32 (positions, poses tx ty tz qx qy qz qw) and uint8 (grey), counts alongside.
nlohmann::json sceneToJson(const ViewScene& scene);

/// Standard base64 (RFC 4648, with padding).
std::string base64(const void* data, size_t bytes);

}  // namespace dsmloop::view
