#pragma once
// Trajectory evaluation that reproduces evo (evo_ape / evo_rpe) step by step:
//   1. association: for each pose of the shorter trajectory, the nearest timestamp of the longer
//      one within max_diff (evo's sync.associate_trajectories: pairs in the shorter one's order, a
//      pose of the longer one may be used twice, ties go to the earlier pose; equal lengths: the
//      estimate is "shorter"). Time differences are computed on the doubles evo would read from
//      the files (see evoSeconds), so that near-ties in files with few decimals go the same way. KITTI trajectories (by_index) are paired by index and must have the
//      same length.
//   2. alignment of the estimate onto the reference: Umeyama SE(3) (--align), Sim(3) (--align
//      --correct_scale), scale only (--correct_scale), or the first pose (--align_origin); the
//      first n_to_align pairs are used (-1: all).
//   3. APE: per pose, error of E = T_est^-1 * T_ref; RPE: per pair (i, j),
//      E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) with Q the reference and P the estimate; pairs are delta
//      frames apart, or delta metres of travelled path (of the aligned estimate, or of the
//      reference with pairs_from_reference), consecutive or all (evo's filters).
//   4. statistics as evo: rmse, mean, median, std (population), min, max, sse.
// Poses are T_world_cam (camera-to-world); timestamps int64 ns.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

/// What part of the error pose E is measured (evo's -r/--pose_relation).
enum class PoseRelation { TransPart, AngleDeg, AngleRad, RotPart, Full };
/// Accepts evo's names: trans_part, angle_deg, angle_rad, rot_part, full. Throws InputError.
PoseRelation parsePoseRelation(const std::string& name);
std::string toString(PoseRelation r);     ///< evo's short name
std::string describe(PoseRelation r);     ///< "translation part", ...
std::string unitOf(PoseRelation r);       ///< "m", "deg", "rad", "unit-less"

struct EvalOptions {
  double max_diff_s = 0.01;    ///< association: max |t_ref - t_est| in seconds (evo --t_max_diff)
  double offset_s = 0.0;       ///< association: added to the estimate's timestamps (evo --t_offset)
  bool align = false;          ///< Umeyama SE(3) alignment (evo -a)
  bool correct_scale = false;  ///< with align: Sim(3); alone: scale only (evo -s)
  bool align_origin = false;   ///< align the first poses (evo --align_origin)
  int n_to_align = -1;         ///< use only the first n pairs for alignment; -1 all (evo --n_to_align)
  std::string pose_relation = "trans_part";  ///< for both APE and RPE (evo -r)
  double delta = 1;            ///< RPE: distance of the pairs (evo --delta)
  std::string delta_unit = "f";  ///< "f" frames (an integer >= 1), "m" metres of path, "d"/"r" degrees/radians of rotation (evo --delta_unit)
  bool all_pairs = false;      ///< RPE: every i, not only i = 0, delta, 2 delta, ... (evo --all_pairs)
  double rel_delta_tol = 0.1;  ///< RPE, metres or angles with all_pairs: accept |x - delta| <= tol * delta
  bool pairs_from_reference = false;  ///< RPE, metres: measure the path on the reference (evo --pairs_from_reference)
  std::string project_to_plane;  ///< "", "xy", "xz" or "yz": flatten both after alignment (evo --project_to_plane)

  template <class V>
  void visit(V& v) {
    v("max_diff_s", max_diff_s); v("offset_s", offset_s); v("align", align);
    v("correct_scale", correct_scale); v("align_origin", align_origin); v("n_to_align", n_to_align);
    v("pose_relation", pose_relation); v("delta", delta); v("delta_unit", delta_unit);
    v("all_pairs", all_pairs); v("rel_delta_tol", rel_delta_tol); v("pairs_from_reference", pairs_from_reference);
    v("project_to_plane", project_to_plane);
  }
  void check() const;
};

/// The matched pairs: ref.t_ns[ref_idx[k]] pairs with est.t_ns[est_idx[k]].
struct Association {
  std::vector<size_t> ref_idx, est_idx;
  size_t size() const { return ref_idx.size(); }
};

/// The double evo would read for this time in seconds: the one nearest to t_ns * 1e-9 exactly.
double evoSeconds(int64_t t_ns);

/// Associates as evo does (see the top of this file). Throws InputError when nothing matches or
/// when index-paired trajectories differ in length.
Association associate(const Trajectory& ref, const Trajectory& est, double max_diff_s, double offset_s);

/// The sub-trajectory at the given indices (in that order).
Trajectory select(const Trajectory& traj, const std::vector<size_t>& idx);

struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0, sse = 0;
};
/// evo's statistics; throws std::invalid_argument for an empty vector.
ErrorStats errorStats(const std::vector<double>& errors);

struct Alignment {
  Sim3 S_ref_est;           ///< applied to the estimate's positions (identity if no alignment)
  bool degenerate = false;  ///< Umeyama on collinear positions: rotation about the line is arbitrary
};
/// Aligns est (already associated with ref, same length) onto ref in place, as evo does: positions
/// p -> S_ref_est * p, rotations R -> R(S_ref_est) * R. Throws InputError when scale is requested
/// but the estimate's positions all coincide.
Alignment alignTrajectory(Trajectory& est, const Trajectory& ref, const EvalOptions& options);
/// Projects every pose into a plane as evo does: the normal coordinate of the position is zeroed and
/// the rotation replaced by the rotation about the normal by the matching static-xyz Euler angle.
/// plane: "xy", "xz" or "yz"; throws InputError otherwise.
void projectToPlane(Trajectory& traj, const std::string& plane);

/// Human-readable description of the alignment, as in evo's titles.
std::string alignmentTitle(const EvalOptions& options);

/// Error of one error pose E under a relation.
double poseError(const SE3& E, PoseRelation relation);

struct MetricResult {
  std::string name;               ///< "APE" or "RPE"
  std::string title;              ///< "APE w.r.t. translation part (m)" (+ alignment line)
  std::string unit;
  std::vector<double> errors;
  std::vector<int64_t> t_ns;      ///< timestamp of the estimate pose (APE) or of the pair's 2nd pose (RPE)
  ErrorStats stats;
};

/// Errors of aligned, associated trajectories of equal length.
MetricResult computeApe(const Trajectory& ref, const Trajectory& est, PoseRelation relation);
MetricResult computeRpe(const Trajectory& ref, const Trajectory& est, PoseRelation relation, int delta,
                        bool all_pairs);

using IndexPairs = std::vector<std::pair<size_t, size_t>>;
/// evo's filter_pairs_by_index: (0, d), (d, 2d), ... or, with all_pairs, (i, i + d) for every i.
IndexPairs rpePairsByFrames(size_t n, int delta, bool all_pairs);
/// evo's filter_pairs_by_path over traj's positions: consecutive pairs between the poses where the
/// accumulated path first reaches delta_m (then restarts); with all_pairs, for every i the j whose
/// path from i is nearest to delta_m, if within tol_m.
IndexPairs rpePairsByPath(const Trajectory& traj, double delta_m, double tol_m, bool all_pairs);
/// evo's filter_pairs_by_angle over traj's rotations (delta_rad in radians, at most pi): consecutive
/// pairs where the rotation angle accumulated pose to pose reaches delta_rad; with all_pairs, every
/// (i, j > i) whose direct relative rotation angle is within tol_rad of delta_rad.
IndexPairs rpePairsByAngle(const Trajectory& traj, double delta_rad, double tol_rad, bool all_pairs);
/// RPE over given pairs; `what` describes them in the title ("for delta = 1 (frames) ...").
/// Throws InputError when there are no pairs.
MetricResult computeRpe(const Trajectory& ref, const Trajectory& est, PoseRelation relation,
                        const IndexPairs& pairs, const std::string& what);
/// The pairs EvalOptions asks for, on associated and aligned trajectories.
IndexPairs rpePairs(const Trajectory& ref, const Trajectory& est, const EvalOptions& options);

struct EvalResult {
  size_t ref_poses = 0, est_poses = 0;
  Association association;
  Trajectory ref_matched, est_aligned;  ///< associated poses; the estimate after alignment
  Alignment alignment;
  MetricResult ape, rpe;
};

/// The whole evaluation: associate, align, APE and (unless with_rpe is false) RPE. Calls
/// options.check(). RPE without any pair leaves r.rpe empty (stats.count == 0) with a title saying so.
EvalResult evaluate(const Trajectory& ref, const Trajectory& est, const EvalOptions& options, bool with_rpe = true);

/// Length of the path through the positions, in metres (sum of the steps between poses).
double pathLength(const Trajectory& traj);

}  // namespace dsmloop
