#include "dsmloop/system/window_mapper.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_group.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "dsmloop/frontend/point_selector.h"
#include "dsmloop/mapping/covisible_selection.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/system/window_rule.h"
#include "grey8.h"

namespace dsmloop {

WindowMapper::WindowMapper(const PinholeCamera& camera, const SystemOptions& options, KeyframeHandoff& handoff, SystemStats& stats,
                           StageTimings& timings)
    : cam_(camera),
      options_(options),
      cell_size_(selectionCellSize(camera.width, camera.height, options.selector.target_points)),
      handoff_(handoff),
      map_(handoff.map()),
      stats_(stats),
      timings_(timings) {}

std::vector<Keyframe*> WindowMapper::window() { return window_; }

PinholeCamera WindowMapper::camera() const { return cam_.withFocalScale(std::exp(focal_log_scale_)); }

namespace {
// Projects every `stride`-th point of `k` (outliers left out) into the camera `cam` at
// camera-from-world `T_new_world`; `in_view(uv)` for each that lands at least `border` pixels
// inside the image in front of it. Returns the number of points tried.
template <class F>
int forEachPointInView(const Keyframe& k, const SE3& T_new_world, const PinholeCamera& cam, size_t stride, double border,
                       F&& in_view) {
  const SE3 T_nk = T_new_world * k.T_world_cam;
  int n = 0;
  for (size_t j = 0; j < k.points.size(); j += stride) {
    const MapPoint& p = k.points[j];
    if (p.outlier) continue;
    ++n;
    const Vec3 X = T_nk * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
    if (X.z() <= 1e-3) continue;
    const Vec2 uv = cam.project(X);
    if (cam.inImage(uv, border)) in_view(uv);
  }
  return n;
}
}  // namespace

std::optional<double> WindowMapper::visibleShare(const Keyframe& k, const SE3& T_new_world, size_t stride, double border) const {
  int seen = 0;
  const int n = forEachPointInView(k, T_new_world, camera(), stride, border, [&](const Vec2&) { ++seen; });
  if (n == 0) return std::nullopt;
  return static_cast<double>(seen) / n;
}

void WindowMapper::updateWindow(const Keyframe& newest) {
  // DSO's rule for which keyframe leaves a full window, on the camera centres: keyframes that
  // hardly see into the newest one leave first; otherwise the one with the smallest
  // -sqrt(d(k, newest)) * sum_j 1 / d(k, j), which keeps the window spread out in space (a
  // purely temporal window loses its well-triangulated keyframes when the camera turns).
  const SE3 T_new_world = newest.T_world_cam.inverse();
  auto centre = [](const Keyframe* k) -> Vec3 { return k->T_world_cam.translation(); };
  const int min_frames = std::max(2, options_.window_size - 2);
  for (size_t i = 0; i + 1 < window_.size() && static_cast<int>(window_.size()) > min_frames;) {
    if (window_[i] != &newest && visibleShare(*window_[i], T_new_world, 2, 4).value_or(1.0) < options_.window_min_visible) {
      window_.erase(window_.begin() + static_cast<std::ptrdiff_t>(i));
      continue;
    }
    ++i;
  }
  while (static_cast<int>(window_.size()) > options_.window_size) {
    std::vector<Vec3> centres;
    for (size_t i = 0; i + 1 < window_.size(); ++i) centres.push_back(centre(window_[i]));
    window_.erase(window_.begin() + static_cast<std::ptrdiff_t>(keyframeToDrop(centres, centre(&newest))));
  }
}

std::vector<Keyframe*> WindowMapper::covisible(const Keyframe& newest, const std::vector<Keyframe*>& temporal) {
  std::vector<std::pair<double, Keyframe*>> scored;
  if (options_.covisible_keyframes == 0) return {};
  const SE3 T_new_world = newest.T_world_cam.inverse();
  const Vec3 dir_new = newest.T_world_cam.rotation().col(2);
  for (size_t i = 0; i < map_.size(); ++i) {
    Keyframe& k = map_.keyframe(i);
    if (k.segment != segment_ || k.points.empty()) continue;
    if (reuse_recent_ >= 0 && newest.id - k.id > reuse_recent_ && k.id > reuse_horizon_) continue;  // not yet corrected by a loop
    if (std::find(temporal.begin(), temporal.end(), &k) != temporal.end()) continue;
    if (k.T_world_cam.rotation().col(2).dot(dir_new) < 0.5) continue;  // more than 60 degrees apart
    const double ratio = visibleShare(k, T_new_world, 4, 8).value_or(0.0);
    if (ratio >= options_.covisible_min_ratio) scored.push_back({ratio, &k});
  }
  std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<Keyframe*> out;
  if (options_.covisible_selection == "distance" && !scored.empty()) {
    const PinholeCamera cam = camera();
    auto project = [&](const Keyframe& k, std::vector<Vec2>& px) {
      forEachPointInView(k, T_new_world, cam, 2, 0, [&](const Vec2& uv) { px.push_back(uv); });
    };
    std::vector<Vec2> window_px;
    for (const Keyframe* k : temporal) project(*k, window_px);
    std::vector<CovisibleCandidate> cands(scored.size());
    for (size_t i = 0; i < scored.size(); ++i) project(*scored[i].second, cands[i].pixels);
    for (int i : selectByDistanceMap(cam.width, cam.height, window_px, cands, options_.covisible_keyframes))
      out.push_back(scored[static_cast<size_t>(i)].second);
    return out;
  }
  for (size_t i = 0; i < scored.size() && static_cast<int>(out.size()) < options_.covisible_keyframes; ++i) out.push_back(scored[i].second);
  return out;
}

Keyframe& WindowMapper::createKeyframe(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure,
                                 const SE3& T_world_cam, const AffineLight& light) {
  auto kf = std::make_unique<Keyframe>();
  kf->image = image.clone();
  kf->last_used = map_.size() + 1;
  kf->id = static_cast<int>(map_.size());
  kf->frame_index = index;
  kf->t_ns = t_ns;
  kf->T_world_cam = T_world_cam;
  kf->light = light;
  kf->exposure = exposure;
  kf->pyramid = std::move(pyr);
  kf->segment = segment_;
  std::lock_guard<std::mutex> lock(map_.mutex());
  Keyframe& ref = map_.addKeyframe(std::move(kf));
  if (!window_.empty() && window_.back()->segment != segment_) window_.clear();
  window_.push_back(&ref);
  return ref;
}

void WindowMapper::selectCandidates(Keyframe& kf, const cv::Mat& image) {
  Timer t;
  std::vector<Eigen::Vector2f> corner_px;
  std::vector<Corner> corners;
  if (options_.corners) {
    CornerOptions co = options_.corner;
    co.cell_px = cell_size_;
    const CornerSet cs = extractCorners(grey8(image), co);
    corners = cs.corners;
    for (const Corner& c : corners) corner_px.emplace_back(c.px.x, c.px.y);
  }
  const SelectedPoints sel = selectPoints(kf.pyramid, options_.selector, corner_px, cell_size_);
  const PyramidLevel& L = kf.pyramid.level(0);
  kf.candidates.clear();
  kf.corners.clear();
  for (size_t i = 0; i < corners.size(); ++i) {
    const Corner& c = corners[i];
    if (c.px.x < 4 || c.px.y < 4 || c.px.x > L.width - 5 || c.px.y > L.height - 5) continue;
    KeyframeCorner kc;
    kc.u = c.px.x;
    kc.v = c.px.y;
    kc.angle = c.angle_deg;
    kc.octave = c.octave;
    kc.descriptor = c.descriptor;
    kf.corners.push_back(kc);
    CandidatePoint cp;
    initCandidate(cp, L, c.px.x, c.px.y);
    cp.is_corner = true;
    cp.corner_index = static_cast<int>(kf.corners.size()) - 1;
    kf.candidates.push_back(cp);
  }
  for (const Eigen::Vector2i& p : sel.pixels) {
    CandidatePoint cp;
    initCandidate(cp, L, static_cast<float>(p.x()), static_cast<float>(p.y()));
    kf.candidates.push_back(cp);
  }
  timings_.add("select", t.elapsedMs());
}

void WindowMapper::traceAndActivate(Keyframe& target, int min_traces) {
  Timer t;
  std::vector<Keyframe*> win = window();
  const PyramidLevel& T = target.pyramid.level(0);
  const EpipolarOptions& eo = options_.epipolar;
  const PinholeCamera cam = camera();
  size_t active = 0;
  for (Keyframe* k : win)
    for (const MapPoint& p : k->points) active += p.outlier ? 0 : 1;
  const int budget = std::max(0, options_.active_points - static_cast<int>(active));
  // Collect activatable candidates first, then activate an even subset within the budget.
  struct Act { Keyframe* host; size_t idx; float idepth; };
  std::vector<Act> acts;
  int status_count[5] = {0, 0, 0, 0, 0};
  // The searches are independent: run them in parallel into a flat result list, then apply them
  // in order (the outcome does not depend on the threads).
  struct Job { Keyframe* host; size_t idx; SE3 T_th; float alpha, beta; };
  std::vector<Job> jobs;
  for (Keyframe* host : win) {
    if (host == &target) continue;
    const SE3 T_th = target.T_world_cam.inverse() * host->T_world_cam;
    const float alpha = static_cast<float>(AffineLight::alpha(host->light, target.light, host->exposure, target.exposure));
    const float beta = static_cast<float>(target.light.b - alpha * host->light.b);
    for (size_t i = 0; i < host->candidates.size(); ++i)
      if (!host->candidates[i].bad) jobs.push_back({host, i, T_th, alpha, beta});
  }
  std::vector<EpipolarResult> results(jobs.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, jobs.size(), 64), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t j = r.begin(); j != r.end(); ++j) {
      const Job& jb = jobs[j];
      results[j] = searchEpipolar(jb.host->candidates[jb.idx], cam, T, jb.T_th, jb.alpha, jb.beta, eo);
    }
  });
  for (size_t j = 0; j < jobs.size(); ++j) {
    {
      Keyframe* host = jobs[j].host;
      const size_t i = jobs[j].idx;
      CandidatePoint& c = host->candidates[i];
      const EpipolarResult& r = results[j];
      ++status_count[static_cast<int>(r.status)];
      if (r.status == EpipolarStatus::OutOfImage) continue;
      if (r.status != EpipolarStatus::Good) {
        if (r.status == EpipolarStatus::BadMatch && c.traced == 0 && r.length_px > 0 && r.energy > 2 * eo.max_residual) c.bad = true;
        continue;
      }
      c.idepth_min = r.idepth_min;
      c.idepth_max = r.idepth_max;
      c.quality = r.quality;
      ++c.traced;
      const float mid = 0.5f * (r.idepth_min + r.idepth_max);
      if (mid > 0 && (r.idepth_max - r.idepth_min) / mid < options_.activate_max_rel_interval &&
          c.traced >= min_traces)
        acts.push_back({host, i, r.idepth});
    }
  }
  const size_t n_act = std::min(acts.size(), static_cast<size_t>(budget));
  spdlog::debug("trace into kf {}: good {} out {} bad {} no-baseline {}; activatable {}, budget {}, activated {}", target.id,
                status_count[0], status_count[1], status_count[3], status_count[4], acts.size(), budget, n_act);
  if (n_act > 0) {
    const double step = static_cast<double>(acts.size()) / static_cast<double>(n_act);
    for (size_t k = 0; k < n_act; ++k) {
      const Act& a = acts[static_cast<size_t>(k * step)];
      CandidatePoint& c = a.host->candidates[a.idx];
      MapPoint p;
      p.u = c.u;
      p.v = c.v;
      p.idepth = a.idepth;
      p.intensity = c.intensity;
      p.weight = c.weight;
      p.grad_sq = c.grad_sq;
      p.is_corner = c.is_corner;
      p.corner_index = c.corner_index;
      a.host->points.push_back(p);
      c.bad = true;  // consumed
    }
  }
  // Drop consumed candidates (the target's own are being selected meanwhile: not touched).
  for (Keyframe* host : win) {
    if (host == &target) continue;
    auto& cs = host->candidates;
    cs.erase(std::remove_if(cs.begin(), cs.end(), [](const CandidatePoint& c) { return c.bad; }), cs.end());
  }
  timings_.add("trace", t.elapsedMs());
}

void WindowMapper::optimiseWindow() {
  Timer t;
  std::vector<Keyframe*> win = window();
  // Gauge: the oldest keyframe(s) of the window stay fixed (a monocular window has 7 gauge
  // freedoms). The scale is held by the fixed keyframes outside the window that the BA also
  // sees: the covisible ones and the anchors below. Fixing the two oldest window keyframes
  // instead ties the scale to the one short baseline between them, and its error then carries
  // over from window to window (on KITTI sub-sequences the scale collapsed 10x that way).
  // Right after initialisation (two keyframes) only the first is fixed.
  const size_t n_fixed = win.size() > 2 ? static_cast<size_t>(options_.fixed_keyframes) : 1;
  for (size_t i = 0; i < win.size(); ++i) win[i]->fixed = (i < n_fixed);
  const size_t n_window = win.size();
  std::vector<Keyframe*> cov = covisible(*win.back(), win), frozen;
  for (Keyframe* k : cov) k->fixed = true;
  // A loaded map's keyframes with --localise-only: targets only (after the anchors).
  const auto is_frozen = [this](const Keyframe* k) { return k->id < frozen_below_; };
  std::copy_if(cov.begin(), cov.end(), std::back_inserter(frozen), is_frozen);
  cov.erase(std::remove_if(cov.begin(), cov.end(), is_frozen), cov.end());
  for (Keyframe* k : cov) win.push_back(k);
  // Anchors: the newest keyframes that left the window (and are not covisible ones), fixed, as
  // targets of the window's points only (their own points stay out, as DSM keeps old keyframes
  // as fixed targets): the window's scale is held by several fixed poses along the path just
  // behind it. (With their points in the BA too: KITTI backwards worse, and slower.)
  int n_anchor = 0;
  for (size_t i = map_.size(); i-- > 0 && n_anchor < options_.anchor_keyframes;) {
    Keyframe& k = map_.keyframe(i);
    if (k.segment != segment_) break;
    if (std::find(win.begin(), win.end(), &k) != win.end() || std::find(frozen.begin(), frozen.end(), &k) != frozen.end()) continue;
    k.fixed = true;
    win.push_back(&k);
    ++n_anchor;
  }
  for (Keyframe* k : frozen) win.push_back(k);
  const size_t targets_only = static_cast<size_t>(n_anchor) + frozen.size();
  for (Keyframe* k : win) {
    if (k->dormant()) {  // re-enters the window
      if (k->image.empty()) k->image = k->compact_image->decode();
      k->pyramid = ImagePyramid(k->image, options_.tracker.levels);
    }
    k->last_used = map_.size();
  }
  if (ba_hook_) ba_hook_(win, targets_only);
  const BundleAdjustmentReport rep =
      bundleAdjust(win, cam_, options_.ba, targets_only, options_.ba.focal_prior > 0 && !focal_held_ ? &focal_log_scale_ : nullptr);
  last_ba_rms_ = rep.final_rms;
  spdlog::debug("BA: {} kfs, {} points, {} residuals, rms {:.2f} -> {:.2f}, {} outliers, {} iterations, {} passes, focal info {:.3g} focal x{:.4f}",
                win.size(), rep.points, rep.residuals, rep.initial_rms, rep.final_rms, rep.outliers_removed, rep.iterations,
                rep.passes, rep.focal_information, std::exp(focal_log_scale_));
  if (spdlog::should_log(spdlog::level::debug)) {
    // Which frames the BA saw: window (w), covisible (c) and anchor (a) keyframes by frame index.
    std::string who;
    for (size_t i = 0; i < win.size(); ++i)
      who += fmt::format(" {}{}", i < n_window ? "w" : (i < n_window + cov.size() ? "c" : "a"), win[i]->frame_index);
    spdlog::debug("BA keyframes:{}", who);
  }
  // Remove outlier points from the window keyframes.
  for (Keyframe* k : win) {
    if (is_frozen(k)) continue;
    auto& ps = k->points;
    ps.erase(std::remove_if(ps.begin(), ps.end(), [](const MapPoint& p) { return p.outlier; }), ps.end());
  }
  timings_.add("ba", t.elapsedMs());
}

void WindowMapper::addToPlaceDatabase(Keyframe& kf, const std::vector<Keyframe*>& near) {
  Timer t;
  std::vector<OrbDescriptor> desc;
  desc.reserve(kf.corners.size());
  for (const KeyframeCorner& c : kf.corners) desc.push_back(c.descriptor);
  const BowVector bow = vocabulary_->transform(desc);
  std::unordered_set<KeyframeId> excluded;
  for (const Keyframe* k : near) excluded.insert(k->id);
  // Reference score: the previous keyframe, as ORB-SLAM and LDSO normalise.
  double ref_score = 0;
  if (kf.id > 0 && database_.contains(kf.id - 1)) ref_score = Vocabulary::score(bow, database_.bow(kf.id - 1));
  PlaceQueryOptions q = options_.place;
  const std::vector<PlaceCandidate> cands = database_.query(bow, q, ref_score, excluded);
  kf.place_candidates.clear();
  for (const PlaceCandidate& c : cands) kf.place_candidates.push_back({static_cast<int>(c.id), c.normalised});
  ++stats_.place_queries;
  stats_.place_candidates += static_cast<int>(kf.place_candidates.size());
  database_.add(kf.id, bow);
  timings_.add("place", t.elapsedMs());
}

std::unique_ptr<Tracker> WindowMapper::makeTracker(Keyframe& ref, const std::vector<Keyframe*>* covisible_of_ref, const ImagePyramid* pyramid) {
  std::vector<ReferencePoint> pts;
  const PinholeCamera cam = camera();
  const SE3 T_ref_world = ref.T_world_cam.inverse();
  std::vector<Keyframe*> hosts = window();
  for (Keyframe* k : covisible_of_ref ? *covisible_of_ref : covisible(ref, hosts)) hosts.push_back(k);
  for (Keyframe* host : hosts) {
    const SE3 T_rh = T_ref_world * host->T_world_cam;
    for (const MapPoint& p : host->points) {
      if (p.outlier) continue;
      const Vec3 X = T_rh * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
      if (X.z() <= 1e-3) continue;
      const Vec2 uv = cam.project(X);
      if (!cam.inImage(uv, 3)) continue;
      pts.push_back({static_cast<float>(uv.x()), static_cast<float>(uv.y()), static_cast<float>(1.0 / X.z())});
    }
  }
  auto tracker = std::make_unique<Tracker>(cam, options_.tracker);
  tracker->setReference(pyramid ? pyramid : &ref.pyramid, pts);
  return tracker;
}

std::vector<const Keyframe*> WindowMapper::localMapOf(const Keyframe& kf) const {
  std::vector<const Keyframe*> hosts;
  const int lo = std::max(0, kf.id - 3), hi = std::min(static_cast<int>(map_.size()) - 1, kf.id + 3);
  for (int i = lo; i <= hi; ++i) {
    const Keyframe& k = map_.keyframe(static_cast<size_t>(i));
    if (k.segment == kf.segment) hosts.push_back(&k);
  }
  for (const Keyframe* k : window_)
    if (k->segment == kf.segment && std::find(hosts.begin(), hosts.end(), k) == hosts.end()) hosts.push_back(k);
  return hosts;
}

std::vector<int> WindowMapper::windowIds() const {
  std::vector<int> ids;
  for (const Keyframe* k : window_) ids.push_back(k->id);
  return ids;
}

void WindowMapper::adoptLoadedMap(int n, bool frozen) {
  left_window_.assign(static_cast<size_t>(n), true);
  reuse_horizon_ = std::max(reuse_horizon_, n - 1);
  frozen_below_ = frozen ? n : 0;
  focal_held_ = true;
  for (int i = 0; i < n; ++i) map_.keyframe(static_cast<size_t>(i)).fixed = true;
}

void WindowMapper::fixAllKeyframes() {
  for (size_t i = 0; i < map_.size(); ++i) map_.keyframe(i).fixed = true;
}

std::optional<std::pair<Keyframe*, Keyframe*>> WindowMapper::initialMap(KeyframeJob first, KeyframeJob second, const InitResult& init) {
  segment_ = first.segment;
  const size_t map_size_before = map_.size();
  Keyframe& kf0 = createKeyframe(std::move(first.pyr), first.image, first.index, first.t_ns, first.exposure, first.T_world_cam,
                                 first.light);
  selectCandidates(kf0, first.image);
  Keyframe& kf1 = createKeyframe(std::move(second.pyr), second.image, second.index, second.t_ns, second.exposure,
                                 second.T_world_cam, second.light);
  // Depth of the first keyframe's candidates by epipolar search in the current frame.
  const float id_lo = static_cast<float>(1.0 / (init.max_depth * 3.0));
  const float id_hi = static_cast<float>(1.0 / (init.min_depth * 0.33));
  for (CandidatePoint& c : kf0.candidates) {
    c.idepth_min = id_lo;
    c.idepth_max = id_hi;
  }
  traceAndActivate(kf1, 1);  // the first map has only this one trace
  if (kf0.points.size() < 100) {
    spdlog::debug("initialisation rejected: only {} points got a depth", kf0.points.size());
    // Undo: the map keeps no keyframe of a failed attempt.
    window_.erase(std::remove_if(window_.begin(), window_.end(), [&](const Keyframe* k) { return k->id >= static_cast<int>(map_size_before); }),
                  window_.end());
    map_.truncate(map_size_before);
    return std::nullopt;
  }
  optimiseWindow();
  // Normalise the scale: median inverse depth of the first keyframe's points = 1 (only for the
  // first segment; later segments keep the scale of the anchor as it is).
  selectCandidates(kf1, second.image);
  if (vocabulary_) {
    addToPlaceDatabase(kf0, {&kf0, &kf1});
    addToPlaceDatabase(kf1, {&kf0, &kf1});
  }
  return std::make_pair(&kf0, &kf1);
}

void WindowMapper::mapKeyframe(KeyframeJob job) {
  Timer tk;
  segment_ = job.segment;
  Keyframe& kf = createKeyframe(std::move(job.pyr), job.image, job.index, job.t_ns, job.exposure, job.T_world_cam, job.light);
  updateWindow(kf);
  {
    // The new keyframe's own candidates depend only on its image: selected while the window's
    // candidates are traced into it and the window is optimised (which never touch them).
    tbb::task_group select;
    select.run([&] { selectCandidates(kf, job.image); });
    traceAndActivate(kf, options_.activate_min_traces);
    optimiseWindow();
    select.wait();
  }
  // Older keyframes leave the window: fixed, candidates dropped, kept in the map.
  std::vector<Keyframe*> win = window();
  for (size_t i = 0; i + 1 < map_.size(); ++i) {
    Keyframe& k = map_.keyframe(i);
    if (std::find(win.begin(), win.end(), &k) == win.end()) {
      k.fixed = true;
      k.candidates.clear();
      k.candidates.shrink_to_fit();
      // Its last window BA is done: its image is compressed (kept that way while dormant) and
      // the final hook sees it once.
      if (left_window_.size() < map_.size()) left_window_.resize(map_.size(), false);
      if (!left_window_[i]) {
        left_window_[i] = true;
        if (!k.compact_image) k.compact_image = CompactImage::encode(k.image);
        if (final_hook_) final_hook_(k);
      }
      // Dormant: not in a BA for dormant_after keyframes, and not one of the newest three (the
      // tracking thread may still be using the previous reference's pyramid). Only the
      // compressed image stays.
      if (options_.dormant_after > 0 && !k.dormant() && i + 3 < map_.size() &&
          map_.size() - k.last_used >= static_cast<size_t>(options_.dormant_after)) {
        k.pyramid = ImagePyramid();
        if (k.compact_image) k.image.release();
      }
    }
  }
  // The covisible keyframes of the new keyframe after its BA: for the place database and the
  // new tracking reference (the same window and poses for both).
  const std::vector<Keyframe*> cov = covisible(kf, win);
  covisible_ids_.clear();
  for (const Keyframe* k : cov) covisible_ids_.push_back(k->id);
  if (vocabulary_) {
    std::vector<Keyframe*> near = win;
    for (Keyframe* k : cov) near.push_back(k);
    addToPlaceDatabase(kf, near);
  }
  ReferenceUpdate up;
  up.tracker = makeTracker(kf, &cov);
  up.kf = &kf;
  up.frame_record = job.frame_record;
  for (const Keyframe* k : window()) up.poses.push_back({k, k->T_world_cam});
  handoff_.publish(std::move(up));
  timings_.add("keyframe", tk.elapsedMs());
}

}  // namespace dsmloop
