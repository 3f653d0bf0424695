#pragma once
// Monocular initialisation: KLT tracks of corners from a first frame, then the essential matrix
// (RANSAC) once the parallax is large enough. Refuses while the camera does not translate
// (too little parallax, too small triangulation angles, or rotation-only motion).
#include <opencv2/core.hpp>
#include <vector>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct InitializerOptions {
  int max_corners = 600;
  double min_parallax_px = 12.0;    ///< median flow (px at 752 wide) before an attempt is made
  double min_angle_deg = 1.0;       ///< median triangulation angle required
  double min_inlier_ratio = 0.7;    ///< essential-matrix inliers among tracked corners
  double retry_min_inlier_ratio = 0.5;  ///< ... from the second attempt of a segment on
  int min_tracks = 60;
  int max_frames = 60;              ///< restart from the current frame after this many frames
  double essential_px = 1.0;        ///< RANSAC inlier distance of the essential matrix (px)

  template <class V>
  void visit(V& v) {
    v("max_corners", max_corners); v("min_parallax_px", min_parallax_px); v("min_angle_deg", min_angle_deg);
    v("min_inlier_ratio", min_inlier_ratio); v("min_tracks", min_tracks); v("max_frames", max_frames);
    v("essential_px", essential_px); v("retry_min_inlier_ratio", retry_min_inlier_ratio);
  }
  void check() const {
    requireOption(max_corners >= 50, "init.max_corners", "must be >= 50");
    requireOption(min_parallax_px > 0, "init.min_parallax_px", "must be > 0");
    requireOption(min_angle_deg > 0, "init.min_angle_deg", "must be > 0");
    requireOption(min_inlier_ratio > 0 && min_inlier_ratio <= 1, "init.min_inlier_ratio", "must be in (0, 1]");
    requireOption(min_tracks >= 8, "init.min_tracks", "must be >= 8");
    requireOption(max_frames >= 2, "init.max_frames", "must be >= 2");
    requireOption(essential_px > 0, "init.essential_px", "must be > 0");
    requireOption(retry_min_inlier_ratio > 0 && retry_min_inlier_ratio <= 1, "init.retry_min_inlier_ratio", "must be in (0, 1]");
  }
};

/// Why there is no map (yet): the initialiser's reasons, and the system's own.
enum class InitFailure {
  None,                ///< initialised (or nothing tried yet)
  TooFewCorners,       ///< the first frame has too few corners to track
  LostTracks,          ///< too few corner tracks survived
  NotEnoughParallax,   ///< the corners hardly moved (the camera stands still or only turns)
  EssentialFailed,     ///< no essential matrix
  TooFewInliers,       ///< too few essential-matrix inliers
  TooFewTriangulated,  ///< too few corners triangulated in front of both cameras
  SmallAngles,         ///< triangulation angles too small (the camera only turns)
  FirstMapTooSmall,    ///< initialised, but too few points got a depth for a first map
  TrackingLost,        ///< tracking was lost and no new map is made yet
  TooFewFrames,        ///< the sequence ended before a pair could be tried
};
/// One line for users: "not enough parallax", ...
const char* toString(InitFailure f);
/// The failure says the camera must translate (it stood still or only turned).
inline bool needsTranslation(InitFailure f) { return f == InitFailure::NotEnoughParallax || f == InitFailure::SmallAngles; }
/// The initialiser must start over with a new first frame (its tracks are gone).
inline bool needsNewFirstFrame(InitFailure f) { return f == InitFailure::TooFewCorners || f == InitFailure::LostTracks; }

struct InitResult {
  bool ok = false;
  SE3 T_cur_first;            ///< pose of the current frame relative to the first (median depth 1)
  double median_depth = 1.0;  ///< of the triangulated corners in the first frame (after scaling: 1)
  double min_depth = 0, max_depth = 0;
  int inliers = 0;
  InitFailure failure = InitFailure::None;  ///< why not (yet)
};

class Initializer {
 public:
  Initializer(const PinholeCamera& cam, const InitializerOptions& options);
  /// Starts over with `image` (CV_8U, undistorted) as the first frame. `retry`: an earlier attempt
  /// of the same segment failed, so the weaker inlier share (retry_min_inlier_ratio) is accepted:
  /// the strict test first, and a map with a weaker consensus rather than none at all.
  void reset(const cv::Mat& image, bool retry = false);
  bool started() const { return !first_.empty(); }
  /// Tracks the corners into `image`; returns ok when the pair first/current initialises.
  InitResult addFrame(const cv::Mat& image);
  int framesSinceFirst() const { return frames_; }

 private:
  PinholeCamera cam_;
  InitializerOptions options_;
  cv::Mat first_, prev_;
  std::vector<cv::Point2f> pts_first_, pts_prev_;
  int frames_ = 0;
  bool retry_ = false;
};

}  // namespace dsmloop
