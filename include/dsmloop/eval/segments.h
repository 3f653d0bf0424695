#pragma once
// Evaluation that a single Sim(3) over the whole run cannot give:
//  - per map segment: a run that lost tracking re-initialised a map of its own (its own scale and
//    frame); each segment is aligned on its own and scored, and the frame-weighted mean of the
//    segments' RMSEs is reported, so a broken run cannot hide behind one alignment;
//  - silent failures: frames with a pose that is wrong over a short span while tracking did not
//    report a loss (issue 18's definition, made precise in countSilentFailures).
// The segments and the play order come from a run's tracking.csv (dsmloop run's per-frame log).
#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "dsmloop/eval/eval.h"

namespace dsmloop {

/// One row of a run's tracking.csv, as far as the evaluation needs it (play order).
struct TrackedFrame {
  int64_t t_ns = 0;
  bool posed = false;  ///< the frame has a pose (tracked = 1)
  int segment = -1;    ///< its map segment (-1: no pose)
};

/// Reads tracking.csv (docs/run.md). Files written before the `segment` column existed: a new
/// segment starts at every frame posed by the initialiser that follows one that was not (the
/// frames resumed by a relocalisation then count to the new segment). Throws InputError (one
/// line, naming the file and the line) for a file that is not a tracking log.
std::vector<TrackedFrame> readTrackingLog(const std::string& path);
/// The same on the file's text; `source` names it in error messages.
std::vector<TrackedFrame> parseTrackingLog(const std::string& text, const std::string& source);

/// The segment of every pose of `est`: the log's row with the nearest timestamp within
/// max_diff_s. Throws InputError when a pose has no row (the log is another run's) or its row
/// says the frame has no pose.
std::vector<int> segmentsOfPoses(const Trajectory& est, const std::vector<TrackedFrame>& log, double max_diff_s);

struct SegmentScore {
  int segment = -1;
  size_t poses = 0;    ///< associated poses of the segment
  double path_m = 0;   ///< the reference's path over them
  bool scored = false; ///< at least min_poses poses (else listed only)
  double scale = 1;    ///< of its own alignment
  ErrorStats ape;      ///< APE after its own alignment (when scored)
};
struct PerSegmentResult {
  std::vector<SegmentScore> segments;  ///< by segment id
  size_t poses_scored = 0, poses_unscored = 0;
  double weighted_rmse = 0;  ///< sum(poses * rmse) / sum(poses) over the scored segments
};
/// APE of each segment aligned on its own with `options`' alignment (est_segment[k]: the segment
/// of est's pose k). Segments with fewer than min_poses associated poses are not scored. Throws
/// InputError when no segment can be scored.
PerSegmentResult evaluatePerSegment(const Trajectory& ref, const Trajectory& est, const std::vector<int>& est_segment,
                                    const EvalOptions& options, size_t min_poses = 10);

struct SilentFailureOptions {
  int window = 10;             ///< frames back (play order) the relative pose is measured over
  double median_factor = 5;    ///< relative bound: times the run's median error
  double path_share = 0.05;    ///< absolute translation bound: share of the path over the window
  double angle_deg = 1;        ///< absolute rotation bound
  int min_segment_poses = 10;  ///< shorter segments are not checked (no alignment of their own)

  template <class V>
  void visit(V& v) {
    v("window", window); v("median_factor", median_factor); v("path_share", path_share);
    v("angle_deg", angle_deg); v("min_segment_poses", min_segment_poses);
  }
  void check() const;
};
struct SilentFailure {
  int64_t t_ns = 0;     ///< the frame
  int64_t from_t_ns = 0;  ///< the frame the relative pose is measured from
  int segment = -1;
  double t_err = 0, r_err_deg = 0, path_m = 0;
};
struct SilentFailureResult {
  size_t checked = 0;            ///< frames with a pose and a frame of their segment behind them
  double median_t = 0, median_r_deg = 0;
  double bound_t_factor = 0;     ///< median_factor * median_t
  double bound_r_deg = 0;        ///< angle_deg
  std::vector<SilentFailure> failures;
};
/// Frames with a pose whose relative pose over the `window` frames before it (play order, the
/// same segment; the oldest frame of the segment within the window when the frame `window` back
/// is in another one or has no pose) is wrong: with E = (Q_j^-1 Q_i)^-1 (P_j^-1 P_i) on the
/// estimate aligned per segment (options' alignment, Sim(3) for a monocular run), a failure has
///   |t(E)| > max(median_factor * median |t|, path_share * reference path from j to i), or
///   angle(E) > angle_deg,
/// the median over all frames checked. The translation takes the larger of two bounds: the
/// relative one alone flags a near-perfect run's ordinary noise, the path share alone every frame
/// of a camera that hovers (5 % of almost no path). The rotation bound is absolute: it has no
/// hovering case, and a run drifting in rotation on most of its frames raises its own median
/// (seen: 1.8 degrees per 10 frames on a render turning at 100 degrees/s; a bound relative to it
/// counted none). A run wrong only in its scale on most frames is left to the APE and the
/// per-segment APE. `log` gives the play order, the segments and the frames without a pose
/// (reported lost or not yet initialised: not checked); empty: est's order, one segment.
SilentFailureResult countSilentFailures(const Trajectory& ref, const Trajectory& est, const std::vector<TrackedFrame>& log,
                                        const EvalOptions& options, const SilentFailureOptions& silent = {});

/// {weighted_rmse, poses_scored, poses_unscored, segments: [{segment, poses, path_m, scored, rmse, scale}]}
nlohmann::json perSegmentJson(const PerSegmentResult& r);
/// {checked, failures, median_t, median_r_deg, bounds, frames: [...]}: at most max_listed frames.
nlohmann::json silentFailuresJson(const SilentFailureResult& r, const SilentFailureOptions& options = {}, size_t max_listed = 100);

}  // namespace dsmloop
