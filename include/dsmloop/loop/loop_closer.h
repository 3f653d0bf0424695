#pragma once
// LoopCloser: the loop-closing stage (its own thread; inline in the deterministic mode).
//
// Input: keyframes whose points are final (they have just left the active window), as snapshots
// taken in the mapping thread. Each becomes a vertex of a Sim(3) pose graph (odometry and
// covisibility edges to the older vertices of its map segment) and is a place-recognition query:
// the keyframe database's candidates, minus the vertices connected to the query in the graph and
// the keyframes near it in time, scored at least as high as the query's own covisible neighbours
// (ORB-SLAM's rule), from any map segment. The best candidates are verified (verifyLoop: ORB
// matches, PnP both ways, Sim(3) refinement); an accepted loop becomes a loop edge and starts a
// pose-graph optimisation (GNC / TLS on the loop edges, chi-square check, rollback). Its result
// is posted as a MapCorrection, which the System applies to the map when the mapper is idle and
// then reports back with correctionApplied(). The closer waits for that before it takes the next
// keyframe, so that its own state and the map never disagree.
//
// Units. Keyframe poses are SE(3) in the map, but a correction changes each keyframe's scale.
// The closer keeps, per vertex, a Sim(3) pose S_world_cam in the keyframe's *original* units (the
// point depths it had when it became a vertex) and its cumulative scale sc (current depths =
// sc * original depths); edges are stored in original units, so every optimisation can use all
// edges as measured.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/io/camera.h"
#include "dsmloop/loop/direct_loop_refine.h"
#include "dsmloop/loop/pose_graph.h"
#include "dsmloop/loop/sim3_verify.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

struct LoopClosingOptions {
  bool enabled = true;            ///< --loop on|off
  int candidates = 3;             ///< database candidates verified per query (best BoW score first)
  /// A candidate's raw BoW score must reach this share of the lowest score between the query and
  /// its covisible neighbours (ORB-SLAM's minimum-score rule: at least as similar as a keyframe
  /// known to show the same place). 0: no such rule.
  double min_score_ratio = 1.0;
  double min_score = 0.01;        ///< absolute floor on the raw BoW score
  /// Candidates of the query's own segment must be at least this many keyframes older (besides
  /// not being connected to it in the graph): a revisit, not the recent past.
  int min_keyframe_gap = 20;
  int covisibility_edges = 5;     ///< at most this many covisibility edges from a new vertex (best shared share first)
  int covisibility_search = 40;   ///< ... searched among this many previous vertices of its segment
  double covisibility_min_share = 0.15;  ///< share of the new vertex's points seen by the older one
  /// Edge uncertainties (standard deviations; the information is their inverse square, diagonal in
  /// the tangent [rho, omega, sigma]). Translations are in shares of the median scene depth of
  /// the edge's first keyframe (map units are arbitrary; the depth sets what a keyframe can
  /// measure), so that the chi-square tests of the pose graph mean the same on a desk and a street.
  /// Odometry/covisibility: the window BA's relative poses are good to about a percent of the
  /// depth, but drift (above all of the scale) comes in steps: a loose sigma lets a pose graph
  /// spread a real loop's correction; covisibility edges are weighted by their shared share on top. Loops: one Sim(3)
  /// from ~30-100 corners, looser.
  double odometry_translation_sigma = 0.03, odometry_rotation_sigma_deg = 0.5, odometry_scale_sigma = 0.03;
  double loop_translation_sigma = 0.02, loop_rotation_sigma_deg = 0.5, loop_scale_sigma = 0.02;
  /// With loops on, the mapper's covisible keyframes (DSM's LMCW) may be restricted to the newest
  /// `reuse_recent` keyframes and those a loop correction has made consistent with the current
  /// map: a drifted part of the map is then reused only after a loop has corrected it. -1 (the
  /// default): no restriction, DSM's reuse of the whole map. Measured (docs/BENCHMARKS.md): 0
  /// turns a rendered room loop with a 1 % focal error from 1.25 m into 0.018 m (deterministic
  /// mode), but raises KITTI 0-199 backwards from 0.69-0.78 to 1.07-1.23 m, where reusing
  /// consistent old keyframes holds the scale; a photometric agreement test in place of the age
  /// rule did neither (1.24 m, 1.25 m).
  int reuse_recent = -1;
  /// A verified loop that needs an optimisation is first compared with the map: the translation
  /// between the two keyframes that the loop measures and the one the map has now may differ by
  /// the drift accumulated on the way between them, taken as at most this share of the distance
  /// travelled from the matched keyframe to the query (issue 17 calls a loop false beyond 20 %
  /// against the ground truth). Beyond it the loop is rejected as "implausible" without the
  /// pose-graph optimisation it would otherwise cost (about a second on a few hundred keyframes
  /// with GNC rejecting it). Only within one map segment. 0: off.
  double max_drift_share = 0.2;
  bool final_optimisation = true; ///< a last pose-graph optimisation over all loops at the end of the run
  /// Corners without a map point of their own take the inverse depth of the nearest point of the
  /// local map (the window and the keyframes next to it, projected into the keyframe) within
  /// this radius (px; mapping/corner_depths.h). 0 (the default): the corners' own points only.
  /// Measured at 3 (docs/BENCHMARKS.md, "Loop closure: corner depths"): the desk's loops are
  /// found (recall 0 -> 1.0 both ways, 0 false), but the EuRoC-driven room renders get worse on
  /// 8 of 11 (more loops, less exact ones), so it is not the default.
  double corner_depth_radius_px = 0.0;
  Sim3VerifyOptions verify;
  /// Direct re-measurement of every verified loop (direct_loop_refine.h): the corners' Sim(3) is
  /// good to 1-5 % of the loop's length, the photometric alignment to a few tenths of a percent.
  DirectLoopOptions direct;
  PoseGraphOptions graph;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled); v("candidates", candidates); v("min_score_ratio", min_score_ratio); v("min_score", min_score);
    v("min_keyframe_gap", min_keyframe_gap); v("covisibility_edges", covisibility_edges);
    v("covisibility_search", covisibility_search); v("covisibility_min_share", covisibility_min_share);
    v("odometry_translation_sigma", odometry_translation_sigma); v("odometry_rotation_sigma_deg", odometry_rotation_sigma_deg);
    v("odometry_scale_sigma", odometry_scale_sigma); v("loop_translation_sigma", loop_translation_sigma);
    v("loop_rotation_sigma_deg", loop_rotation_sigma_deg); v("loop_scale_sigma", loop_scale_sigma);
    v("reuse_recent", reuse_recent); v("max_drift_share", max_drift_share); v("final_optimisation", final_optimisation); v("corner_depth_radius_px", corner_depth_radius_px); v("verify", verify); v("direct", direct); v("graph", graph);
  }
  void check() const;
};

/// One verified candidate (a row of loops.csv).
struct LoopRecord {
  int query_kf = -1, match_kf = -1;
  int64_t query_t_ns = 0, match_t_ns = 0;
  double bow_score = 0;
  Sim3VerifyResult verification;  ///< S_match_query: the Sim(3) the loop edge uses (the direct one when `direct` is "ok")
  std::string direct;             ///< the direct refinement: "ok", its failure reason (the corners' Sim(3) kept), "off", or "" (not verified)
  bool accepted = false;        ///< in the map after its pose-graph optimisation
  std::string reason;           ///< why not ("" when accepted): the verification's, or graph_outlier / rolled_back / superseded
  double pgo_ms = 0;
};

struct LoopStats {
  int queries = 0, candidates = 0, verified = 0, accepted = 0;
  int consistent_loops = 0;  ///< accepted loops the map already agreed with (no optimisation needed)
  std::map<std::string, int> rejected;  ///< by reason
  std::map<std::string, int> direct;    ///< direct refinements of verified loops by outcome ("ok" or the failure reason)
  int pgo_runs = 0;
  double pgo_ms_total = 0, pgo_ms_max = 0;
  std::vector<double> verify_ms;        ///< per verified candidate
  std::vector<double> latency_ms;       ///< keyframe retired -> its correction applied
};

/// World-side corrections for the keyframes: new T_world_cam = (C * T_world_cam).se3(), depths
/// multiplied by the scale of C * T_world_cam (inverse depths divided by it).
struct MapCorrection {
  int generation = 0;
  struct Entry {
    int id = -1, segment = 0;
    Sim3 C;
  };
  std::vector<Entry> vertices;       ///< by id
  std::vector<std::pair<int, int>> segment_merges;  ///< (old segment, new segment): relabel
  /// The correction of a keyframe: its own when it is a vertex, else the newest vertex's of its
  /// segment that is older than it (a keyframe made while the optimisation ran follows its
  /// reference), else the oldest vertex's of its segment (a segment's first keyframes can still
  /// be in the window at its first loop), else identity.
  Sim3 forKeyframe(int id, int segment) const;
  /// The segment a keyframe belongs to after the merges.
  int mergedSegment(int segment) const;
};

/// Applies `corr` to a keyframe: pose, point and candidate depths. Returns the keyframe's scale
/// factor (its camera-frame lengths are multiplied by it).
double applyCorrection(const MapCorrection& corr, Keyframe& kf);

class LoopCloser {
 public:
  /// `database` holds every keyframe's BoW vector (added by the mapper); both must outlive this.
  /// threaded = false: every call does its work inline (deterministic mode).
  LoopCloser(const LoopClosingOptions& options, const Vocabulary& vocabulary, const KeyframeDatabase& database,
             bool threaded, uint64_t seed);
  ~LoopCloser();
  LoopCloser(const LoopCloser&) = delete;
  LoopCloser& operator=(const LoopCloser&) = delete;

  /// Mapping thread: `kf` has left the active window (its points are final). Copies what the
  /// closer needs; never blocks on verification.
  /// `corner_idepth` (by corner index, 0: none): the corners' depths as the System found them
  /// (mapping/corner_depths.h); null: the corners' own map points only.
  void addKeyframe(const Keyframe& kf, const PinholeCamera& camera, const std::vector<double>* corner_idepth = nullptr);
  /// A keyframe of a map loaded from a file (`--load-map`; before the first addKeyframe): a
  /// vertex held fixed in every optimisation (the loaded map keeps its frame and scale; its own
  /// pose-graph edges are not in the file), a candidate for the queries, never a query itself.
  void addMapKeyframe(const Keyframe& kf, const PinholeCamera& camera, const std::vector<double>* corner_idepth = nullptr);
  /// The correction waiting to be applied (a copy), if any. Any thread.
  std::optional<MapCorrection> pendingCorrection() const;
  /// Call once the System has applied the pending correction to the map (mapper idle).
  void correctionApplied(int generation);
  /// Waits until every submitted keyframe has been processed (or a correction is pending).
  void waitIdle();
  /// End of run: processes what is queued, then a last optimisation over all loop edges
  /// (options.final_optimisation); the returned correction must be applied and acknowledged.
  std::optional<MapCorrection> finalOptimisation();

  std::vector<LoopRecord> records() const;
  LoopStats stats() const;
  /// Accepted loop edges (query id, match id), for plots.
  std::vector<std::pair<int, int>> acceptedLoops() const;

 private:
  struct Snapshot;
  struct Vertex;
  struct Edge {
    int i = -1, j = -1;  ///< vertex ids (keyframe ids): x_i = S_i_j * x_j, original units
    Sim3 S_i_j;
    Mat7 information;
    PoseGraphEdgeKind kind = PoseGraphEdgeKind::Odometry;
    int record = -1;     ///< loop edges: index into records_
  };
  void run();
  /// After new work: wakes the thread, or (inline mode) processes what can be processed now.
  void wakeOrDrain(std::unique_lock<std::mutex>& lock);
  void drainInline(std::unique_lock<std::mutex>& lock);
  /// Processes one snapshot (lock held by caller released inside for the heavy parts).
  void process(std::unique_ptr<Snapshot> s, std::unique_lock<std::mutex>& lock);
  /// The closer's copy of a keyframe.
  std::unique_ptr<Snapshot> snapshot(const Keyframe& kf, const PinholeCamera& camera, const std::vector<double>* corner_idepth) const;
  /// `link`: with odometry and covisibility edges to the older vertices of its segment.
  void addVertex(const Snapshot& s, bool link = true);
  std::vector<std::pair<int, double>> queryCandidates(const Snapshot& s) const;
  /// Runs the pose graph over every vertex and edge; posts the correction unless rolled back.
  /// Returns false when the newest loop edge was rejected.
  bool optimiseAndPost(int newest_loop_record, int64_t retired_ns);
  bool canProcess() const { return !pending_ && !queue_.empty(); }
  /// An edge's chi-square at the current vertex poses.
  double chi2(const Edge& e) const;

  LoopClosingOptions options_;
  const Vocabulary& vocabulary_;
  const KeyframeDatabase& database_;
  bool threaded_;
  uint64_t seed_;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::unique_ptr<Snapshot>> queue_;
  bool busy_ = false, stop_ = false;
  std::optional<MapCorrection> pending_;
  int generation_ = 0;
  int64_t pending_retired_ns_ = 0;
  std::map<int, std::unique_ptr<Vertex>> vertices_;  ///< by keyframe id
  std::vector<Edge> edges_;
  std::vector<LoopRecord> records_;
  LoopStats stats_;
  std::thread thread_;
};

}  // namespace dsmloop
