#pragma once
// Frame tracking: coarse-to-fine direct image alignment (SE3 + affine brightness) of a frame
// against the reference keyframe's projected inverse-depth map.
#include <string>
#include <vector>

#include "dsmloop/geometry/se3.h"
#include "dsmloop/image/pyramid.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/util/options.h"
#include "dsmloop/util/student_t.h"

namespace dsmloop {

struct TrackerOptions {
  int levels = 5;                 ///< pyramid levels used (coarsest first)
  int max_iterations = 8;         ///< Gauss-Newton iterations per level
  double huber_px = 9.0;          ///< Huber threshold on the photometric residual (grey levels)
  double cutoff = 30.0;           ///< residuals above this (at level 0) count as outliers
  double lost_rmse = 25.0;        ///< tracking is lost when the final RMSE exceeds this
  double min_inlier_ratio = 0.3;  ///< ... or when fewer inliers than this share remain
  int max_points = 6000;          ///< reference points used (evenly subsampled above this)
  double affine_prior = 0.0;      ///< weight of the prior pulling (a, b) to zero (0 = none)
  double max_affine_a = 1.0;      ///< |relative log gain| above this counts as lost
  /// Robust model of the residuals: "huber" (huber_px) or "tdist" (DSM: a Student's t fitted to
  /// each level's residuals at its start, IRLS weights from it, residuals beyond its
  /// inlier_percentile quantile left out of the fit). The loss test (cutoff, lost_rmse,
  /// min_inlier_ratio) is the same for both.
  std::string robust = "huber";
  double inlier_percentile = 0.95;  ///< tdist: quantile of the fitted t beyond which a residual is an outlier

  template <class V>
  void visit(V& v) {
    v("levels", levels); v("max_iterations", max_iterations); v("huber_px", huber_px);
    v("cutoff", cutoff); v("lost_rmse", lost_rmse); v("min_inlier_ratio", min_inlier_ratio);
    v("max_points", max_points); v("affine_prior", affine_prior); v("max_affine_a", max_affine_a);
    v("robust", robust); v("inlier_percentile", inlier_percentile);
  }
  void check() const {
    requireOption(levels >= 1 && levels <= 8, "tracker.levels", "must be in [1, 8]");
    requireOption(max_iterations >= 1, "tracker.max_iterations", "must be >= 1");
    requireOption(huber_px > 0, "tracker.huber_px", "must be > 0");
    requireOption(cutoff > 0, "tracker.cutoff", "must be > 0");
    requireOption(lost_rmse > 0, "tracker.lost_rmse", "must be > 0");
    requireOption(min_inlier_ratio >= 0 && min_inlier_ratio <= 1, "tracker.min_inlier_ratio", "must be in [0, 1]");
    requireOption(max_points >= 50, "tracker.max_points", "must be >= 50");
    requireOption(affine_prior >= 0, "tracker.affine_prior", "must be >= 0");
    requireOption(max_affine_a > 0, "tracker.max_affine_a", "must be > 0");
    requireOption(robust == "huber" || robust == "tdist", "tracker.robust", "must be huber or tdist");
    requireOption(inlier_percentile > 0.5 && inlier_percentile < 1, "tracker.inlier_percentile", "must be in (0.5, 1)");
  }
};

/// A point of the reference depth map: pixel in the reference keyframe and its inverse depth.
struct ReferencePoint {
  float u, v, idepth;
};

struct TrackResult {
  bool ok = false;
  SE3 T_cur_ref;
  double a = 0, b = 0;    ///< relative affine brightness: I_cur ~ exp(a) * I_ref + b
  double rmse = 0;        ///< RMSE of the inlier residuals at level 0
  double inlier_ratio = 0;  ///< inliers / reference points in front of the camera (those that left the image count as outliers)
  double visible_ratio = 0; ///< reference points that project into the image at the fit
  int points = 0;           ///< reference points in front of the camera at level 0
  int inliers = 0;          ///< of them, residual within the cutoff at level 0
  int visible = 0;          ///< reference points that project into the image at the fit
  double flow_t = 0;      ///< RMS optical flow caused by translation only (px)
  double flow_rt = 0;     ///< RMS optical flow caused by rotation and translation (px)
  double tdist_nu = 0, tdist_sigma = 0;  ///< robust tdist: the t fitted at level 0 (0: Huber)
};

class Tracker {
 public:
  Tracker(const PinholeCamera& camera, const TrackerOptions& options);

  /// Sets the reference keyframe image and its depth map (points at level 0).
  void setReference(const ImagePyramid* ref, const std::vector<ReferencePoint>& points);
  bool hasReference() const { return ref_ != nullptr; }
  size_t referencePoints() const { return levels_.empty() ? 0 : levels_[0].size(); }
  /// The reference points (level 0) that project into the image of a frame at T_cur_ref, in that
  /// frame's camera coordinates (what the frame is tracked against: the viewer draws them).
  std::vector<Eigen::Vector3f> pointsInView(const SE3& T_cur_ref) const;

  /// Aligns `cur` starting from T_cur_ref and (a, b). Always returns the best estimate;
  /// result.ok is false when the alignment is judged lost.
  TrackResult track(const ImagePyramid& cur, const SE3& T_cur_ref_init, double a_init, double b_init) const;

  /// RMSE at the coarsest level for a pose hypothesis without optimising (for ranking hypotheses).
  double coarseCost(const ImagePyramid& cur, const SE3& T_cur_ref, double a, double b) const;

 private:
  struct LevelPoint {
    float u, v, idepth, ref_i;
    Eigen::Vector3f ray;  // (u - cx) / fx, (v - cy) / fy, 1 at this level
  };
  /// The robust model of one level: Huber (tdist false) or a fitted t with its outlier threshold.
  struct Robust {
    double huber = 9.0;
    bool tdist = false;
    StudentT t;
    double threshold = 0;
  };
  double evaluate(const ImagePyramid& cur, int level, const SE3& T, double a, double b, const Robust& robust,
                  double cutoff, Eigen::Matrix<double, 8, 8>* H, Eigen::Matrix<double, 8, 1>* g,
                  int* n_in, int* n_total, double* sum_sq_in, std::vector<float>* residuals = nullptr) const;

  std::vector<PinholeCamera> cams_;
  TrackerOptions options_;
  const ImagePyramid* ref_ = nullptr;
  std::vector<std::vector<LevelPoint>> levels_;
};

/// Share of the reference points still in view that a fit explains (inliers / visible points;
/// 0 when none is visible; at most 1). A right fit explains nearly all of them (0.83-1.0 on the
/// shared real sequences); points that left the view do not count against it.
inline double explainedShare(const TrackResult& r) { return r.visible > 0 ? static_cast<double>(r.inliers) / r.visible : 0.0; }

/// Tracks `cur` from each of `starts` (with brightness a, b) and keeps in `best` the fit that
/// explains the largest share of the visible points: a fit replaces the kept one only when it is
/// ok and explains at least `margin` more. Returns the index of the start that won, or -1 when
/// `best` stayed as it was.
int keepMostExplaining(const Tracker& tracker, const ImagePyramid& cur, const std::vector<SE3>& starts, double a, double b,
                       double margin, TrackResult& best);

}  // namespace dsmloop
