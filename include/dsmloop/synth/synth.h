#pragma once
// Synthetic sequences with exact ground truth: scene + trajectory + camera + realism, rendered
// in memory (Synthesizer) or written as a EuRoC/ASL dataset (renderDataset). See docs/synth.md.
//
//   dsmloop::synth::SynthOptions o;          // room, circle, EuRoC cam0, ideal camera
//   o.frames = 100;
//   dsmloop::synth::Synthesizer s(o);
//   dsmloop::synth::RenderedFrame f = s.renderFrame(0);     // f.image, f.depth; s.pose(0)
//   dsmloop::synth::RenderedFrame g = s.renderAt(some_T_world_cam);
//   dsmloop::synth::renderDataset(o, "out/room");           // files on disk
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dsmloop/io/camera.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/camera.h"
#include "dsmloop/synth/motion.h"
#include "dsmloop/synth/renderer.h"
#include "dsmloop/synth/scene.h"
#include "dsmloop/util/error.h"

namespace dsmloop::synth {

/// A second camera (mav0/cam1), rigidly mounted with cam0 and rendered at the same instants.
struct StereoOptions {
  bool enabled = false;
  /// "euroc": EuRoC MAV's cam1 (its intrinsics and distortion, its pose relative to cam0; no
  /// distortion when cam0 has none); "baseline": cam0's intrinsics, `baseline_m` to the right
  /// along cam0's x axis (KITTI: 0.54 m); "auto": euroc for a 752x480 cam0, baseline otherwise.
  std::string rig = "auto";
  double baseline_m = 0.54;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled); v("rig", rig); v("baseline_m", baseline_m);
  }
  void check() const;
};

struct SynthOptions {
  SceneOptions scene;
  TrajectoryOptions trajectory;
  SynthCameraOptions camera;
  RealismOptions realism;
  StereoOptions stereo;
  int frames = 200;  ///< 0: every frame the trajectory file covers from start_s
  int64_t seed = 1;                              ///< textures, scene details and noise
  int64_t start_time_ns = 1500000000000000000;   ///< timestamp of the first frame
  bool write_depth = false;                      ///< also write mav0/cam0/depth/<t_ns>.png
  int png_compression = 1;                       ///< 0..9 (zlib level of the image files)

  template <class V>
  void visit(V& v) {
    v("scene", scene); v("trajectory", trajectory); v("camera", camera); v("realism", realism); v("stereo", stereo);
    v("frames", frames); v("seed", seed); v("start_time_ns", start_time_ns); v("write_depth", write_depth);
    v("png_compression", png_compression);
  }
  void check() const;
};

/// Builds everything once; renders any frame on demand (thread-safe, deterministic).
class Synthesizer {
 public:
  /// Throws InputError for bad options, an unknown scene or trajectory, or a trajectory file
  /// too short for the requested frames.
  explicit Synthesizer(const SynthOptions& options);
  ~Synthesizer();

  /// The options used (frames resolved when 0 was asked for).
  const SynthOptions& options() const { return opt_; }
  size_t size() const { return static_cast<size_t>(opt_.frames); }
  /// Number of cameras: 1, or 2 with stereo.
  int cameras() const { return cam1_ ? 2 : 1; }
  int64_t timestampNs(size_t k) const;
  /// Time of frame k in seconds from the start of the trajectory (start_s included).
  double timeS(size_t k) const;
  /// Ground-truth camera-to-world pose of frame k (the middle of its exposure).
  SE3 pose(size_t k) const { return trajectory_->poseAt(timeS(k)); }
  /// Exposure of frame k (auto-exposure is simulated up front, so frames render in any order).
  double exposure(size_t k) const { return exposures_[k]; }
  /// The k-th frame of camera `cam` (0, or 1 with stereo) with all realism options.
  RenderedFrame renderFrame(size_t k, int cam = 0) const;
  /// Pose of cam1 in cam0's frame (identity without stereo).
  const SE3& T_cam0_cam1() const { return T_cam0_cam1_; }
  /// A frame at any pose (ideal camera unless `realism` is given; exposure 1).
  RenderedFrame renderAt(const SE3& T_world_cam) const;
  RenderedFrame renderAt(const SE3& T_world_cam, const RealismOptions& realism, double exposure,
                         uint64_t noise_seed) const;

  /// Ground truth of all frames (camera-to-world, T_body_cam is identity).
  Trajectory groundTruth() const;
  const Scene& scene() const { return *scene_; }
  const SynthCamera& camera(int cam = 0) const { return cam == 1 && cam1_ ? *cam1_ : *camera_; }
  const Renderer& renderer(int cam = 0) const { return cam == 1 && renderer1_ ? *renderer1_ : *renderer_; }
  const SynthTrajectory& trajectory() const { return *trajectory_; }
  /// Calibration of camera `cam` as the dataset readers see it (cam1: T_body_cam = T_cam0_cam1,
  /// the body being cam0).
  CameraCalibration calibration(int cam = 0) const;

 private:
  SynthOptions opt_;
  std::unique_ptr<Scene> scene_;
  std::unique_ptr<SynthCamera> camera_, cam1_;
  std::unique_ptr<Renderer> renderer_, renderer1_;
  SE3 T_cam0_cam1_;
  std::unique_ptr<SynthTrajectory> trajectory_;
  std::vector<double> exposures_;
};

struct SynthResult {
  std::string out_dir;
  size_t frames = 0;
  int cameras = 1;                 ///< 2 with stereo
  Trajectory ground_truth;         ///< camera-to-world, as written
  CameraCalibration calibration;   ///< as written to sensor.yaml
  std::string texture_source;      ///< "procedural" or "procedural+photos (...)"
  std::string trajectory;          ///< description of the trajectory used
  double render_ms = 0;            ///< total wall time spent rendering
  double write_ms = 0;             ///< total wall time spent encoding and writing files
  double wall_s = 0;
};

/// Renders the sequence into out_dir in the EuRoC/ASL layout (see docs/synth.md):
///   mav0/cam0/data/<t_ns>.png, mav0/cam0/data.csv, mav0/cam0/sensor.yaml, mav0/cam0/exposure.csv,
///   [mav0/cam1/... the same for the second camera with stereo],
///   [mav0/cam0/depth/<t_ns>.png], mav0/state_groundtruth_estimate0/data.csv,
///   groundtruth_tum.txt, synth_config.yaml.
/// `progress(done, total)` is called from the calling thread. Throws InputError when out_dir
/// cannot be created or written.
SynthResult renderDataset(const SynthOptions& options, const std::string& out_dir,
                          const std::function<void(size_t, size_t)>& progress = {});

}  // namespace dsmloop::synth
