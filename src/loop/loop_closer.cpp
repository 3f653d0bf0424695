#include "dsmloop/loop/loop_closer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <unordered_set>

#include <spdlog/spdlog.h>

#include "dsmloop/mapping/corner_depths.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

namespace {

int64_t steadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// Diagonal information from standard deviations (translation in units of `depth`).
Mat7 information(double t_sigma, double r_sigma_deg, double s_sigma, double depth) {
  Mat7 info = Mat7::Zero();
  const double st = t_sigma * depth, sr = r_sigma_deg * M_PI / 180.0;
  info.diagonal() << Vec3::Constant(1.0 / (st * st)), Vec3::Constant(1.0 / (sr * sr)), 1.0 / (s_sigma * s_sigma);
  return info;
}

double medianDepth(const std::vector<Vec3>& points) {
  if (points.empty()) return 1.0;
  std::vector<double> z;
  for (const Vec3& p : points) z.push_back(p.z());
  std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
  return std::max(1e-6, z[z.size() / 2]);
}

/// A keyframe's copied view and points after its camera-frame lengths were multiplied by f.
void rescale(LoopView& view, std::vector<Vec3>& points, DirectLoopSide& direct, double f) {
  for (double& d : view.idepth) d /= f;
  for (Vec3& p : points) p *= f;
  const float inv = static_cast<float>(1.0 / f);
  for (ReferencePoint& p : direct.points) p.idepth *= inv;
}

/// x -> s x (identity rotation, no translation).
Sim3 pureScale(double s) { return Sim3(Quat::Identity(), Vec3::Zero(), s); }

constexpr size_t kMaxSamplePoints = 300;  ///< points per vertex kept for covisibility shares
constexpr size_t kMaxDirectPoints = 2000; ///< points per vertex kept for the direct loop refinement
/// Direct-index level for the ORB matching: 1 (the level under the root) for the sparse grid
/// corners; at 2 a third of the true matches fall into different nodes (docs/loop.md).
constexpr int kFeatureVectorDepth = 1;

}  // namespace

void LoopClosingOptions::check() const {
  requireOption(max_drift_share >= 0, "loop.max_drift_share", "must be >= 0 (0: off)");
  requireOption(corner_depth_radius_px >= 0 && corner_depth_radius_px <= 50, "loop.corner_depth_radius_px", "must be in [0, 50] (0: own points only)");
  requireOption(reuse_recent >= -1, "loop.reuse_recent", "must be >= -1 (-1: no gate)");
  requireOption(candidates >= 1, "loop.candidates", "must be >= 1");
  requireOption(min_score_ratio >= 0, "loop.min_score_ratio", "must be >= 0");
  requireOption(min_score >= 0 && min_score <= 1, "loop.min_score", "must be in [0, 1]");
  requireOption(min_keyframe_gap >= 0, "loop.min_keyframe_gap", "must be >= 0");
  requireOption(covisibility_edges >= 0, "loop.covisibility_edges", "must be >= 0");
  requireOption(covisibility_search >= 0, "loop.covisibility_search", "must be >= 0");
  requireOption(covisibility_min_share > 0 && covisibility_min_share <= 1, "loop.covisibility_min_share", "must be in (0, 1]");
  for (double v : {odometry_translation_sigma, odometry_rotation_sigma_deg, odometry_scale_sigma, loop_translation_sigma,
                   loop_rotation_sigma_deg, loop_scale_sigma})
    requireOption(v > 0, "loop.*_sigma", "must be > 0");
  verify.check();
  direct.check();
  graph.check();
}

Sim3 MapCorrection::forKeyframe(int id, int segment) const {
  // vertices are sorted by id: the keyframe itself, else the newest older vertex of its segment.
  auto it = std::lower_bound(vertices.begin(), vertices.end(), id, [](const Entry& e, int v) { return e.id < v; });
  if (it != vertices.end() && it->id == id) return it->C;
  for (auto older = it; older != vertices.begin();) {
    --older;
    if (older->segment == segment) return older->C;
  }
  // Older than every vertex of its segment (a segment's first keyframes may still be in the
  // window when its first loop is closed): the oldest vertex of the segment's.
  for (; it != vertices.end(); ++it)
    if (it->segment == segment) return it->C;
  return Sim3();
}

int MapCorrection::mergedSegment(int segment) const {
  for (const auto& [from, to] : segment_merges)
    if (segment == from) segment = to;
  return segment;
}

double applyCorrection(const MapCorrection& corr, Keyframe& kf) {
  const Sim3 S = corr.forKeyframe(kf.id, kf.segment) * Sim3(kf.T_world_cam);
  const double f = S.scale();
  kf.T_world_cam = S.se3();
  const float inv = static_cast<float>(1.0 / f);
  for (MapPoint& p : kf.points) p.idepth *= inv;
  for (CandidatePoint& c : kf.candidates) {
    c.idepth_min *= inv;
    if (c.idepth_max > 0) c.idepth_max *= inv;
  }
  kf.segment = corr.mergedSegment(kf.segment);
  return f;
}

struct LoopCloser::Snapshot {
  int id = -1, segment = 0;
  int64_t t_ns = 0, retired_ns = 0;
  SE3 T_world_cam;
  LoopView view;
  std::vector<Vec3> points;  ///< sample of the keyframe's points in its camera frame
  DirectLoopSide direct;     ///< camera and points for the direct refinement (no image: see `image`)
  std::shared_ptr<const CompactImage> image;  ///< the keyframe's compressed image (shared with the map)
};

struct LoopCloser::Vertex {
  int id = -1, segment = 0;
  int64_t t_ns = 0;
  Sim3 S_world_cam;  ///< original units; scale() == sc
  LoopView view;     ///< current units (idepths divided by the corrections' factors)
  std::vector<Vec3> points;  ///< current units
  DirectLoopSide direct;     ///< current units; its image is decoded from `image` when a loop is refined
  std::shared_ptr<const CompactImage> image;
  std::vector<int> neighbours;  ///< vertices linked by odometry or covisibility edges
  double depth = 1;  ///< median depth of its points, original units (sets its edges' translation sigma)
  bool fixed = false;  ///< a loaded map's keyframe (addMapKeyframe): never moved
  /// Current pose: camera (current units) to world.
  Sim3 current() const { return S_world_cam * pureScale(1.0 / S_world_cam.scale()); }
};

LoopCloser::LoopCloser(const LoopClosingOptions& options, const Vocabulary& vocabulary, const KeyframeDatabase& database,
                       bool threaded, uint64_t seed)
    : options_(options), vocabulary_(vocabulary), database_(database), threaded_(threaded), seed_(seed) {
  options_.check();
  if (threaded_) thread_ = std::thread([this] { run(); });
}

LoopCloser::~LoopCloser() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LoopCloser::addKeyframe(const Keyframe& kf, const PinholeCamera& camera, const std::vector<double>* corner_idepth) {
  std::unique_ptr<Snapshot> s = snapshot(kf, camera, corner_idepth);
  std::unique_lock<std::mutex> lock(mutex_);
  queue_.push_back(std::move(s));
  wakeOrDrain(lock);
}

void LoopCloser::addMapKeyframe(const Keyframe& kf, const PinholeCamera& camera, const std::vector<double>* corner_idepth) {
  const std::unique_ptr<Snapshot> s = snapshot(kf, camera, corner_idepth);
  std::lock_guard<std::mutex> lock(mutex_);
  addVertex(*s, false);
  vertices_.at(s->id)->fixed = true;
}

std::unique_ptr<LoopCloser::Snapshot> LoopCloser::snapshot(const Keyframe& kf, const PinholeCamera& camera,
                                                           const std::vector<double>* given_idepth) const {
  auto s = std::make_unique<Snapshot>();
  s->id = kf.id;
  s->segment = kf.segment;
  s->t_ns = kf.t_ns;
  s->retired_ns = steadyNs();
  s->T_world_cam = kf.T_world_cam;
  s->view.camera = camera;
  const std::vector<double> corner_idepth =
      given_idepth && given_idepth->size() == kf.corners.size() ? *given_idepth : cornerDepths(kf, {}, camera, 0.0);
  for (size_t i = 0; i < kf.corners.size(); ++i) {
    const KeyframeCorner& c = kf.corners[i];
    s->view.px.emplace_back(c.u, c.v);
    s->view.descriptors.push_back(c.descriptor);
    s->view.angle_deg.push_back(c.angle);
    s->view.idepth.push_back(corner_idepth[i]);
  }
  size_t good = 0;
  for (const MapPoint& p : kf.points) good += (!p.outlier && p.idepth > 0);
  const size_t stride = std::max<size_t>(1, good / kMaxSamplePoints);
  size_t k = 0;
  for (const MapPoint& p : kf.points) {
    if (p.outlier || p.idepth <= 0) continue;
    if (k++ % stride == 0) s->points.push_back(camera.unproject(Vec2(p.u, p.v)) / p.idepth);
  }
  if (options_.direct.enabled) {
    s->direct.camera = camera;
    // Made by the mapper when the keyframe left the window (made here for other callers).
    s->image = kf.compact_image ? kf.compact_image : kf.image.empty() ? nullptr : CompactImage::encode(kf.image);
    const size_t dstride = std::max<size_t>(1, (good + kMaxDirectPoints - 1) / kMaxDirectPoints);
    k = 0;
    for (const MapPoint& p : kf.points) {
      if (p.outlier || p.idepth <= 0) continue;
      if (k++ % dstride == 0) s->direct.points.push_back({p.u, p.v, p.idepth});
    }
  }
  return s;
}

void LoopCloser::wakeOrDrain(std::unique_lock<std::mutex>& lock) {
  if (threaded_) {
    lock.unlock();
    cv_.notify_all();
    return;
  }
  drainInline(lock);
}

void LoopCloser::drainInline(std::unique_lock<std::mutex>& lock) {
  while (canProcess()) {
    auto next = std::move(queue_.front());
    queue_.pop_front();
    process(std::move(next), lock);
  }
}

void LoopCloser::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [this] { return stop_ || canProcess(); });
    if (stop_) return;
    auto next = std::move(queue_.front());
    queue_.pop_front();
    busy_ = true;
    process(std::move(next), lock);
    busy_ = false;
    cv_.notify_all();
  }
}

void LoopCloser::waitIdle() {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!threaded_) {
    drainInline(lock);
    return;
  }
  cv_.wait(lock, [this] { return !busy_ && (queue_.empty() || pending_.has_value()); });
}

std::optional<MapCorrection> LoopCloser::pendingCorrection() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return pending_;
}

void LoopCloser::correctionApplied(int generation) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!pending_ || pending_->generation != generation) return;
  const MapCorrection corr = std::move(*pending_);
  pending_.reset();
  // The vertices take their optimised poses; their views and points follow the scale change.
  for (const MapCorrection::Entry& e : corr.vertices) {
    auto it = vertices_.find(e.id);
    if (it == vertices_.end()) continue;
    Vertex& v = *it->second;
    v.segment = corr.mergedSegment(v.segment);
    if (v.fixed) continue;
    const Sim3 S_new = e.C * v.S_world_cam;
    const double f = S_new.scale() / v.S_world_cam.scale();
    v.S_world_cam = S_new;
    rescale(v.view, v.points, v.direct, f);
  }
  // Keyframes queued before the correction was applied were copied from the uncorrected map.
  for (auto& s : queue_) {
    const Sim3 S = corr.forKeyframe(s->id, s->segment) * Sim3(s->T_world_cam);
    const double f = S.scale();
    s->T_world_cam = S.se3();
    rescale(s->view, s->points, s->direct, f);
    s->segment = corr.mergedSegment(s->segment);
  }
  if (pending_retired_ns_ > 0) stats_.latency_ms.push_back((steadyNs() - pending_retired_ns_) * 1e-6);
  pending_retired_ns_ = 0;
  wakeOrDrain(lock);
}

void LoopCloser::addVertex(const Snapshot& s, bool link_edges) {
  auto v = std::make_unique<Vertex>();
  v->id = s.id;
  v->segment = s.segment;
  v->t_ns = s.t_ns;
  v->S_world_cam = Sim3(s.T_world_cam);
  v->view = s.view;
  v->points = s.points;
  v->direct = s.direct;
  v->image = s.image;
  v->depth = medianDepth(v->points);
  BowVector bow;
  vocabulary_.transform(v->view.descriptors, bow, &v->view.features, kFeatureVectorDepth);

  if (!link_edges) {
    vertices_[v->id] = std::move(v);
    return;
  }
  const Sim3 P_new = v->current();
  // Odometry edge: the newest older vertex of the segment. Covisibility edges: older vertices of
  // the segment that see enough of the new vertex's points (searched among the newest ones).
  const Vertex* prev = nullptr;
  std::vector<std::pair<double, const Vertex*>> shared;
  int searched = 0;
  for (auto it = vertices_.rbegin(); it != vertices_.rend() && searched < options_.covisibility_search; ++it) {
    const Vertex& o = *it->second;
    if (o.segment != v->segment) continue;
    ++searched;
    if (!prev) {
      prev = &o;
      continue;
    }
    if (v->points.empty()) continue;
    const Sim3 P_o_new = o.current().inverse() * P_new;
    int seen = 0;
    for (const Vec3& p : v->points) {
      const Vec3 X = P_o_new * p;
      if (X.z() > 1e-6 && s.view.camera.inImage(s.view.camera.project(X), 4)) ++seen;
    }
    const double share = static_cast<double>(seen) / static_cast<double>(v->points.size());
    if (share >= options_.covisibility_min_share) shared.push_back({share, &o});
  }
  std::stable_sort(shared.begin(), shared.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  if (shared.size() > static_cast<size_t>(options_.covisibility_edges)) shared.resize(static_cast<size_t>(options_.covisibility_edges));
  auto link = [&](const Vertex& o, double weight, PoseGraphEdgeKind kind) {
    Edge e;
    e.i = o.id;
    e.j = v->id;
    e.S_i_j = o.S_world_cam.inverse() * v->S_world_cam;
    // o.depth is in o's original units, as the measurement.
    e.information = weight * information(options_.odometry_translation_sigma, options_.odometry_rotation_sigma_deg,
                                         options_.odometry_scale_sigma, o.depth);
    e.kind = kind;
    edges_.push_back(e);
    v->neighbours.push_back(o.id);
    vertices_[o.id]->neighbours.push_back(v->id);
  };
  if (prev) link(*prev, 1.0, PoseGraphEdgeKind::Odometry);
  for (const auto& [share, o] : shared) link(*o, share, PoseGraphEdgeKind::Covisibility);
  vertices_[v->id] = std::move(v);
}

std::vector<std::pair<int, double>> LoopCloser::queryCandidates(const Snapshot& s) const {
  const BowVector bow = database_.bow(s.id);
  if (bow.empty()) return {};
  const Vertex& q = *vertices_.at(s.id);
  // ORB-SLAM's minimum score: the least similar of the query's graph neighbours.
  double ref = 0;
  bool have_ref = false;
  for (int n : q.neighbours) {
    const double sc = database_.score(s.id, n);
    if (sc <= 0) continue;
    ref = have_ref ? std::min(ref, sc) : sc;
    have_ref = true;
  }
  const double floor = std::max(options_.min_score, have_ref ? options_.min_score_ratio * ref : 0.0);
  // Excluded: keyframes not yet in the graph, the query's neighbours and their neighbours, and
  // the recent past of the query's segment.
  std::unordered_set<KeyframeId> near;
  for (int n : q.neighbours) {
    near.insert(n);
    for (int m : vertices_.at(n)->neighbours) near.insert(m);
  }
  auto exclude = [&](KeyframeId id) {
    if (id == s.id || near.count(id)) return true;
    auto it = vertices_.find(static_cast<int>(id));
    if (it == vertices_.end()) return true;
    const Vertex& c = *it->second;
    return c.segment == q.segment && s.id - c.id < options_.min_keyframe_gap;
  };
  PlaceQueryOptions po;
  po.top_n = options_.candidates;
  po.min_score = floor;
  const std::vector<PlaceCandidate> cands = database_.query(bow, po, 0.0, exclude);
  std::vector<std::pair<int, double>> out;
  for (const PlaceCandidate& c : cands) out.push_back({static_cast<int>(c.id), c.score});
  return out;
}

void LoopCloser::process(std::unique_ptr<Snapshot> s, std::unique_lock<std::mutex>& lock) {
  addVertex(*s);
  ++stats_.queries;
  const std::vector<std::pair<int, double>> cands = queryCandidates(*s);
  stats_.candidates += static_cast<int>(cands.size());
  const Vertex& q = *vertices_.at(s->id);
  for (const auto& [cid, score] : cands) {
    const Vertex& m = *vertices_.at(cid);
    // Verification works on copies, without the lock: the views change only in
    // correctionApplied(), which cannot run while no correction is pending.
    const LoopView qv = q.view, mv = m.view;
    lock.unlock();
    Timer t;
    Sim3VerifyResult res = verifyLoop(qv, mv, options_.verify, seed_ + static_cast<uint64_t>(s->id) * 7919u + static_cast<uint64_t>(cid));
    std::string direct;
    if (res.accepted && !options_.direct.enabled) {
      direct = "off";
    } else if (res.accepted) {
      lock.lock();
      DirectLoopSide qd = q.direct, md = m.direct;
      lock.unlock();
      if (q.image) qd.image = q.image->decode();
      if (m.image) md.image = m.image->decode();
      const DirectLoopResult d = refineLoopDirect(qd, md, res.S_match_query, options_.direct);
      direct = d.ok ? "ok" : d.reason;
      spdlog::debug("loop {}-{}: direct refinement {} (explained {:.2f} / {:.2f}, {} scale pairs spread {:.3f}, scale {:.4f} -> {:.4f})", s->id, cid,
                    direct, d.explained_query, d.explained_match, d.scale_pairs, d.scale_spread, res.S_match_query.scale(), d.S_match_query.scale());
      if (d.ok) {
        res.S_match_query = d.S_match_query;
        res.scale = d.S_match_query.scale();
      }
    }
    const double ms = t.elapsedMs();
    lock.lock();
    stats_.verify_ms.push_back(ms);
    ++stats_.verified;
    LoopRecord rec;
    rec.query_kf = q.id;
    rec.match_kf = m.id;
    rec.query_t_ns = q.t_ns;
    rec.match_t_ns = m.t_ns;
    rec.bow_score = score;
    rec.verification = res;
    rec.direct = direct;
    if (!direct.empty()) ++stats_.direct[direct];
    rec.reason = res.accepted ? "" : res.reason;
    records_.push_back(rec);
    if (!res.accepted) {
      ++stats_.rejected[res.reason];
      continue;
    }
    // Loop edge in original units: x_m,orig = (1/sc_m) S (sc_q x_q,orig).
    Edge e;
    e.i = m.id;
    e.j = q.id;
    e.S_i_j = pureScale(1.0 / m.S_world_cam.scale()) * res.S_match_query * pureScale(q.S_world_cam.scale());
    e.information = information(options_.loop_translation_sigma, options_.loop_rotation_sigma_deg, options_.loop_scale_sigma,
                                m.depth);
    e.kind = PoseGraphEdgeKind::Loop;
    e.record = static_cast<int>(records_.size()) - 1;
    edges_.push_back(e);
    // A loop the map already agrees with (an earlier correction closed it, or there is no drift)
    // joins the graph without an optimisation of its own; across segments it still goes through
    // one, whose correction merges them.
    if (m.segment == q.segment && chi2(e) < options_.graph.tls_chi2) {
      records_.back().accepted = true;
      ++stats_.accepted;
      ++stats_.consistent_loops;
      break;
    }
    if (options_.max_drift_share > 0 && m.segment == q.segment) {
      // Distance travelled from m to q (current poses) against the loop's disagreement with the map.
      double travelled = 0;
      const Vertex* prev = nullptr;
      for (auto it = vertices_.find(m.id); it != vertices_.end() && it->first <= q.id; ++it) {
        if (it->second->segment != q.segment) continue;
        if (prev) travelled += (it->second->current().translation() - prev->current().translation()).norm();
        prev = it->second.get();
      }
      // Query centre in the match's frame, as the loop measures it and as the map has it (match units).
      const Vec3 c_loop = res.S_match_query.translation();
      const Vec3 c_map = (m.current().inverse() * q.current()).translation();
      const double disagreement = (c_loop - c_map).norm();  // match units = world units here (current pose scale 1)
      if (disagreement > options_.max_drift_share * travelled) {
        edges_.pop_back();
        records_.back().reason = "implausible";
        ++stats_.rejected["implausible"];
        continue;
      }
    }
    if (optimiseAndPost(e.record, s->retired_ns)) break;  // one loop per query
  }
}

double LoopCloser::chi2(const Edge& e) const {
  const Vec7 r = poseGraphResidual(vertices_.at(e.i)->S_world_cam, vertices_.at(e.j)->S_world_cam, e.S_i_j);
  return r.dot(e.information * r);
}

bool LoopCloser::optimiseAndPost(int newest_loop_record, int64_t retired_ns) {
  std::vector<int> ids;
  std::map<int, int> index;
  std::vector<Sim3> poses;
  for (const auto& [id, v] : vertices_) {
    index[id] = static_cast<int>(ids.size());
    ids.push_back(id);
    poses.push_back(v->S_world_cam);
  }
  // Gauge: the oldest vertex of every connected part of the graph, and a loaded map's vertices.
  std::vector<int> parent(ids.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[static_cast<size_t>(x)] != x) x = parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    return x;
  };
  std::vector<PoseGraphEdge> edges;
  for (const Edge& e : edges_) {
    PoseGraphEdge pe;
    pe.i = index.at(e.i);
    pe.j = index.at(e.j);
    pe.S_i_j = e.S_i_j;
    pe.information = e.information;
    pe.kind = e.kind;
    edges.push_back(pe);
    const int a = find(pe.i), b = find(pe.j);
    if (a != b) parent[static_cast<size_t>(std::max(a, b))] = std::min(a, b);
  }
  std::vector<int> fixed;
  for (size_t i = 0; i < ids.size(); ++i)
    if (find(static_cast<int>(i)) == static_cast<int>(i) || vertices_.at(ids[i])->fixed) fixed.push_back(static_cast<int>(i));
  Timer t;
  const PoseGraphResult res = optimisePoseGraph(poses, edges, fixed, options_.graph);
  const double ms = t.elapsedMs();
  ++stats_.pgo_runs;
  stats_.pgo_ms_total += ms;
  stats_.pgo_ms_max = std::max(stats_.pgo_ms_max, ms);
  if (newest_loop_record >= 0) records_[static_cast<size_t>(newest_loop_record)].pgo_ms = ms;

  auto reject = [&](size_t k, const std::string& why) {
    LoopRecord& r = records_[static_cast<size_t>(edges_[k].record)];
    if (r.accepted) --stats_.accepted;
    r.accepted = false;
    r.reason = why;
    ++stats_.rejected[why];
  };
  bool newest_ok = true;
  if (res.rolled_back) {
    // Roll back the newest loop only: the older ones were consistent before it came.
    for (size_t k = edges_.size(); k-- > 0;)
      if (edges_[k].record == newest_loop_record) {
        reject(k, "rolled_back");
        edges_.erase(edges_.begin() + static_cast<std::ptrdiff_t>(k));
      }
    spdlog::debug("loop: pose graph rolled back ({})", res.reason);
    return false;
  }
  std::vector<Edge> kept;
  for (size_t k = 0; k < edges_.size(); ++k) {
    if (edges_[k].kind == PoseGraphEdgeKind::Loop && !res.loop_inlier[k]) {
      reject(k, "graph_outlier");
      if (edges_[k].record == newest_loop_record) newest_ok = false;
      continue;
    }
    kept.push_back(edges_[k]);
  }
  edges_ = std::move(kept);
  if (newest_loop_record >= 0 && newest_ok) {
    LoopRecord& r = records_[static_cast<size_t>(newest_loop_record)];
    r.accepted = true;
    ++stats_.accepted;
  }
  if (newest_loop_record >= 0 && !newest_ok) return false;
  // The correction, with the segments the loop joins.
  MapCorrection corr;
  corr.generation = ++generation_;
  for (size_t i = 0; i < ids.size(); ++i) {
    const Vertex& v = *vertices_.at(ids[i]);
    corr.vertices.push_back({v.id, v.segment, v.fixed ? Sim3() : res.S_world_cam[i] * v.S_world_cam.inverse()});
  }
  if (newest_loop_record >= 0) {
    const LoopRecord& r = records_[static_cast<size_t>(newest_loop_record)];
    const int sq = vertices_.at(r.query_kf)->segment, sm = vertices_.at(r.match_kf)->segment;
    if (sq != sm) corr.segment_merges.push_back({std::min(sq, sm), std::max(sq, sm)});
  }
  pending_ = std::move(corr);
  pending_retired_ns_ = retired_ns;
  spdlog::debug("loop: correction {} posted ({} vertices, {} edges, {:.1f} ms)", generation_, ids.size(), edges_.size(), ms);
  return true;
}

std::optional<MapCorrection> LoopCloser::finalOptimisation() {
  waitIdle();
  std::unique_lock<std::mutex> lock(mutex_);
  if (pending_) return pending_;
  if (!options_.final_optimisation || stats_.accepted == 0) return std::nullopt;
  if (spdlog::should_log(spdlog::level::debug)) {
    std::vector<double> c;
    for (const Edge& e : edges_)
      if (e.kind == PoseGraphEdgeKind::Loop) c.push_back(chi2(e));
    std::sort(c.begin(), c.end());
    double sum = 0;
    for (double x : c) sum += x;
    if (!c.empty()) spdlog::debug("loop: final: {} loop edges, chi2 mean {:.2f} median {:.2f} max {:.2f}", c.size(), sum / c.size(), c[c.size() / 2], c.back());
  }
  if (optimiseAndPost(-1, 0)) return pending_;
  return std::nullopt;
}

std::vector<LoopRecord> LoopCloser::records() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return records_;
}

LoopStats LoopCloser::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

std::vector<std::pair<int, int>> LoopCloser::acceptedLoops() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::pair<int, int>> out;
  for (const LoopRecord& r : records_)
    if (r.accepted) out.push_back({r.query_kf, r.match_kf});
  return out;
}

}  // namespace dsmloop
