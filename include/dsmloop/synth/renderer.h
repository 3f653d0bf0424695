#pragma once
// Ray-casting renderer: every pixel of the (distorted) synthetic camera is cast along its exact
// ray against the scene's quads (nearest hit wins: exact z-buffering), the texture is sampled
// trilinearly with the mip level of the ray footprint, pixels on geometric edges are
// supersampled (4 rays), and an image formation model turns irradiance into 8-bit grey.
// Work is split into fixed 8x8 tiles, so results do not depend on the number of threads.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/synth/camera.h"
#include "dsmloop/synth/scene.h"

namespace dsmloop::synth {

/// Optional realism. Everything is off by default (ideal linear camera, fixed exposure).
struct RealismOptions {
  double exposure = 1.0;          ///< fixed exposure (gain on irradiance) when auto_exposure is off
  bool auto_exposure = false;     ///< exposure follows the scene brightness with a lag
  double ae_target = 0.45;        ///< target mean brightness (0..1) of auto-exposure
  double ae_speed = 0.25;         ///< fraction (in log space) of the error corrected per frame
  double vignetting = 0.0;        ///< fraction of light lost in the image corners (0 = none)
  double gamma = 1.0;             ///< response curve I = 255 * E^(1/gamma) (1 = linear)
  double noise_sigma = 0.0;       ///< Gaussian sensor noise, grey levels (added before rounding)
  int motion_blur_samples = 1;    ///< sub-frame poses averaged per image (1 = no motion blur)
  double exposure_time_s = 0.01;  ///< time span of the motion-blur integration
  bool edge_antialiasing = true;  ///< supersample pixels on geometric edges (4 rays)

  template <class V>
  void visit(V& v) {
    v("exposure", exposure); v("auto_exposure", auto_exposure); v("ae_target", ae_target);
    v("ae_speed", ae_speed); v("vignetting", vignetting); v("gamma", gamma);
    v("noise_sigma", noise_sigma); v("motion_blur_samples", motion_blur_samples);
    v("exposure_time_s", exposure_time_s); v("edge_antialiasing", edge_antialiasing);
  }
  void check() const;
};

struct RenderedFrame {
  cv::Mat image;       ///< CV_8U, the camera image (distorted like the camera)
  cv::Mat depth;       ///< CV_32F, z-depth in metres in the camera frame per pixel, 0 = no surface
  cv::Mat irradiance;  ///< CV_32F, albedo * shading before exposure, vignetting and response
  cv::Mat quad_id;     ///< CV_32S, quad hit by the pixel centre's ray (-1 = none)
  double exposure = 1.0;
};

class Renderer {
 public:
  /// The scene must be finalized; both must outlive the renderer.
  Renderer(const Scene& scene, const SynthCamera& camera);

  /// Irradiance, depth and quad ids for one pose (depth/ids may be null).
  void renderIrradiance(const SE3& T_world_cam, cv::Mat& irradiance, cv::Mat* depth, cv::Mat* quad_id,
                        bool edge_antialiasing = true) const;
  /// A full frame at pose T_world_cam (which gives depth and ids): irradiance (averaged over
  /// `blur_poses` when given: motion blur), then exposure, vignetting, response and noise
  /// (seeded by noise_seed).
  RenderedFrame render(const SE3& T_world_cam, const RealismOptions& realism, double exposure,
                       uint64_t noise_seed, const std::vector<SE3>& blur_poses = {}) const;
  /// Convenience: one pose, default realism (ideal camera), exposure 1.
  RenderedFrame render(const SE3& T_world_cam) const;

  /// Image formation for one irradiance image (exposure * vignette * E -> response -> noise -> 8 bit).
  cv::Mat formImage(const cv::Mat& irradiance, const RealismOptions& realism, double exposure,
                    uint64_t noise_seed) const;
  /// The vignette factor per pixel (CV_32F, 1 in the centre).
  cv::Mat vignette(double strength) const;

  const SynthCamera& camera() const { return camera_; }
  const Scene& scene() const { return scene_; }

 private:
  /// A pixel region with the cone that holds every ray of its pixels (and their sub-pixel rays).
  struct Tile {
    int x0, y0, x1, y1;
    float axis[3];
    float cos_half;  // cosine of the half-angle of the cone containing all rays of the region
    float sin_half;
    float half;      // half-angle
    int parent = -1;  // index of the enclosing region one level up (-1: the whole image)
  };
  Tile makeRegion(int x0, int y0, int x1, int y1) const;
  const Scene& scene_;
  const SynthCamera& camera_;
  // Culling is hierarchical: quads against the whole image's cone, the survivors against
  // 128-pixel regions, theirs against 32- and then 16-pixel regions, theirs against each 8x8 tile.
  std::vector<std::vector<Tile>> levels_;  // coarse to fine: the whole image, 128, 32, 16
  std::vector<Tile> tiles_;
  /// Quads grouped by where they are (16 m cells over their bounding spheres' centres), with a
  /// sphere holding all their spheres: a cluster whose sphere lies outside the image's cone is
  /// skipped whole, so a frame tests the clusters and the quads of those in view, not every quad
  /// (KITTI 00's street: 1,838 clusters of 67k quads, 130-1,200 of them in view).
  struct Cluster {
    Vec3 centre;
    double radius;
    std::vector<int> quads;  // ascending
  };
  std::vector<Cluster> clusters_;
  std::vector<int> surface_;  // surface_[i + 1]: quad i's surface, surface_[0] = -1 (no hit)
};

}  // namespace dsmloop::synth
