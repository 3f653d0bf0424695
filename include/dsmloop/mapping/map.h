#pragma once
// The global map: every keyframe and every point is kept (DSM does not marginalise); keyframes
// that leave the optimisation window stay in the map, fixed, ready to be reused.
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/image/compact_image.h"
#include "dsmloop/image/pyramid.h"
#include "dsmloop/util/student_t.h"
#include "dsmloop/io/camera.h"

namespace dsmloop {

/// Affine brightness of a frame: observed = exp(a) * irradiance * exposure + b (DSO's model).
struct AffineLight {
  double a = 0.0, b = 0.0;
  /// Coefficients (alpha, beta) mapping the host's intensity to the target's:
  /// I_target ~ alpha * (I_host - b_host) + b_target with alpha = exp(a_t - a_h) * e_t / e_h.
  static double alpha(const AffineLight& host, const AffineLight& target, double exposure_host = 1.0,
                      double exposure_target = 1.0) {
    return std::exp(target.a - host.a) * exposure_target / exposure_host;
  }
};

/// A point with a converged inverse depth, hosted by a keyframe; an ordinary variable of the BA.
struct MapPoint {
  float u = 0, v = 0;      ///< host pixel (level 0, undistorted pinhole)
  float idepth = 1.0f;     ///< inverse depth in the host frame
  std::array<float, kPatternSize> intensity{};  ///< host intensities of the pattern
  std::array<float, kPatternSize> weight{};     ///< gradient-dependent weights of the pattern
  float grad_sq = 0;       ///< squared gradient magnitude at the point
  bool is_corner = false;  ///< created from a FAST corner (has an ORB descriptor)
  int corner_index = -1;   ///< index into the host keyframe's corners
  bool outlier = false;
  int observations = 0;    ///< number of keyframes that see it with a good residual (last BA)
};

/// A candidate point: its inverse depth is an interval searched along epipolar lines.
struct CandidatePoint {
  float u = 0, v = 0;
  float idepth_min = 0.0f, idepth_max = 0.0f;  ///< idepth_max < 0: unbounded (not yet searched)
  std::array<float, kPatternSize> intensity{};
  std::array<float, kPatternSize> weight{};
  float grad_sq = 0;
  float gxx = 0, gxy = 0, gyy = 0;  ///< host gradient structure over the pattern (sum of g g^T)
  float quality = 0;       ///< second-best / best SSD ratio of the last search
  int traced = 0;          ///< successful searches so far
  bool is_corner = false;
  int corner_index = -1;
  bool bad = false;
};

/// A corner of the keyframe image with its ORB descriptor (for place recognition).
struct KeyframeCorner {
  float u = 0, v = 0;
  float angle = 0;
  int octave = 0;
  std::array<uint64_t, 4> descriptor{};
};

struct Keyframe {
  int id = 0;
  size_t frame_index = 0;  ///< index of the frame in play order
  int64_t t_ns = 0;
  SE3 T_world_cam;
  AffineLight light;
  double exposure = 1.0;
  bool fixed = false;  ///< outside the optimisation window
  /// BA robust tdist: the t-distribution of the residuals into this keyframe, fitted in the first
  /// BA it is a target of (DSM fits a keyframe's once, when it is new) and kept (nu 0: not yet).
  StudentT residual_t{0.0, 0.0};
  /// Pyramid of the keyframe's image. Released while the keyframe is dormant (outside the window
  /// and not covisible for a while) and rebuilt from the image when it is used again: the same
  /// values, so results do not depend on when that happens.
  ImagePyramid pyramid;
  /// The undistorted image as tracked (8-bit: 1 byte a pixel; float with photometric
  /// calibration). Released too while dormant, once `compact_image` holds it.
  cv::Mat image;
  /// The image compressed losslessly, made when the keyframe leaves the window (shared with the
  /// loop closer, which decodes it for a loop's direct re-measurement).
  std::shared_ptr<const CompactImage> compact_image;
  size_t last_used = 0;   ///< map size when the keyframe was last in a BA
  bool dormant() const { return pyramid.levels() == 0; }
  /// The image, decoded from `compact_image` when released.
  cv::Mat imageOrDecoded() const { return image.empty() && compact_image ? compact_image->decode() : image; }
  /// Bytes held by each part (what a keyframe costs: docs/reliability.md).
  struct Memory {
    size_t pyramid = 0, image = 0, compact_image = 0, points = 0, candidates = 0, corners = 0, other = 0;
    size_t total() const { return pyramid + image + compact_image + points + candidates + corners + other; }
    Memory& operator+=(const Memory& o);
  };
  Memory memory() const;
  std::vector<MapPoint> points;
  std::vector<CandidatePoint> candidates;
  std::vector<KeyframeCorner> corners;
  int segment = 0;  ///< map segment (a new one starts after tracking is lost)
  /// Place-recognition candidates of this keyframe (older keyframe id, normalised BoW score),
  /// best first, the active window and covisible keyframes excluded: input of loop closure.
  std::vector<std::pair<int, double>> place_candidates;
};

/// Owns all keyframes. Access from several threads goes through mutex().
class Map {
 public:
  Keyframe& addKeyframe(std::unique_ptr<Keyframe> kf) {
    keyframes_.push_back(std::move(kf));
    return *keyframes_.back();
  }
  size_t size() const { return keyframes_.size(); }
  /// Drops the keyframes from index n on (used to undo a failed initialisation).
  void truncate(size_t n) {
    if (n < keyframes_.size()) keyframes_.resize(n);
  }
  Keyframe& keyframe(size_t i) { return *keyframes_[i]; }
  const Keyframe& keyframe(size_t i) const { return *keyframes_[i]; }
  Keyframe& back() { return *keyframes_.back(); }
  std::mutex& mutex() const { return mutex_; }
  size_t numPoints() const {
    size_t n = 0;
    for (const auto& k : keyframes_) n += k->points.size();
    return n;
  }

 private:
  std::vector<std::unique_ptr<Keyframe>> keyframes_;
  mutable std::mutex mutex_;
};

}  // namespace dsmloop
