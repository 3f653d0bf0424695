#include "dsmloop/system/system.h"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/task_group.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/system/motion_model.h"
#include "dsmloop/system/window_rule.h"

namespace dsmloop {

System::System(const PinholeCamera& camera, const SystemOptions& options) : cam_(camera), options_(options) {
  options_.check();
  cv::setRNGSeed(options_.seed);
  tracker_ = std::make_unique<Tracker>(cam_, options_.tracker);
  initializer_ = std::make_unique<Initializer>(cam_, options_.init);
  cell_size_ = selectionCellSize(cam_.width, cam_.height, options_.selector.target_points);
  if (options_.mapping_thread) mapper_ = std::thread([this] { mappingLoop(); });
}

System::~System() {
  {
    std::lock_guard<std::mutex> lock(job_mutex_);
    stop_mapper_ = true;
  }
  job_cv_.notify_all();
  if (mapper_.joinable()) mapper_.join();
}

void System::mappingLoop() {
  for (;;) {
    KeyframeJob job;
    {
      std::unique_lock<std::mutex> lock(job_mutex_);
      job_cv_.wait(lock, [this] { return stop_mapper_ || job_.has_value(); });
      if (stop_mapper_ && !job_) return;
      job = std::move(*job_);
      job_.reset();
    }
    mapKeyframe(std::move(job));
    {
      std::lock_guard<std::mutex> lock(job_mutex_);
      mapper_busy_ = false;
    }
    job_cv_.notify_all();
  }
}

void System::waitMappingIdle() {
  std::unique_lock<std::mutex> lock(job_mutex_);
  job_cv_.wait(lock, [this] { return !mapper_busy_; });
}

void System::finish() {
  waitMappingIdle();
  adoptReference();
}

void System::adoptReference() {
  std::optional<ReferenceUpdate> up;
  {
    std::lock_guard<std::mutex> lock(job_mutex_);
    if (!published_) return;
    up = std::move(published_);
    published_.reset();
  }
  Keyframe* old_ref = ref_ptr_;
  // The motion model is re-expressed relative to the new reference, with the poses as published
  // (consistent with each other; the live ones may be mid-BA of the next keyframe). A previous
  // reference that has left the window is fixed, so its live pose is stable.
  auto published = [&](const Keyframe* k) {
    for (const auto& [kk, T] : up->poses)
      if (kk == k) return T;
    return k->T_world_cam;
  };
  const SE3 T_old_new = published(old_ref).inverse() * published(up->kf);
  T_last_ref_ = T_last_ref_ * T_old_new;
  T_prev_ref_ = T_prev_ref_ * T_old_new;
  last_a_ = 0;
  last_b_ = 0;
  // The keyframe's own frame now follows the keyframe.
  FrameRecord& rec = frames_[up->frame_record];
  rec.ref_kf = up->kf->id;
  rec.T_ref_cam = SE3();
  tracker_ = std::move(up->tracker);
  ref_ptr_ = up->kf;
  first_rmse_ = 0;
}

std::optional<SE3> System::framePose(const FrameRecord& f) const {
  if (!f.tracked || f.ref_kf < 0) return std::nullopt;
  return map_.keyframe(static_cast<size_t>(f.ref_kf)).T_world_cam * f.T_ref_cam;
}

void System::skipFrame(size_t index, int64_t t_ns) {
  ++stats_.frames;
  ++stats_.skipped;
  FrameRecord r;
  r.index = index;
  r.t_ns = t_ns;
  frames_.push_back(r);
}

namespace {
// Six starting guesses: `guess` turned by `angle` radians about each camera axis, either way
// (+x, -x, +y, -y, +z, -z).
std::vector<SE3> rotatedAround(const SE3& guess, double angle) {
  std::vector<SE3> out;
  for (int k = 0; k < 6; ++k) {
    Vec6 d = Vec6::Zero();
    d[3 + k / 2] = (k % 2 ? -1 : 1) * angle;
    out.push_back(SE3::exp(d) * guess);
  }
  return out;
}

// The 8-bit image the corner detector and the initialiser's KLT need: the image itself, or a
// float (irradiance) image rounded and clipped to 0..255.
cv::Mat grey8(const cv::Mat& image) {
  if (image.type() == CV_8U) return image;
  cv::Mat m;
  image.convertTo(m, CV_8U);
  return m;
}
}  // namespace

void System::addFrame(size_t index, int64_t t_ns, const cv::Mat& image, double exposure_ms) {
  if (image.empty() || image.channels() != 1 || (image.type() != CV_8U && image.type() != CV_32F))
    throw std::invalid_argument("System::addFrame: need a grey 8-bit or float image");
  ++stats_.frames;
  const double exposure = exposure_ms > 0 ? exposure_ms : 1.0;
  if (state_ == State::Initialising && lost_segment_ >= 0) {
    if (++frames_since_loss_ > options_.relocalise_frames) {
      lost_segment_ = -1;
      reloc_candidate_.reset();
    } else {
      Timer t;
      ImagePyramid pyr(image, options_.tracker.levels);
      const bool resumed = relocalise(pyr, index);
      timings_.add("relocalise", t.elapsedMs());
      if (resumed) {  // this frame is tracked as usual, from the confirmed candidate
        track(std::move(pyr), image, index, t_ns, exposure);
        return;
      }
    }
  }
  if (state_ == State::Initialising) {
    Timer t;
    initialise(image, index, t_ns, exposure);
    timings_.add("initialise", t.elapsedMs());
    return;
  }
  Timer t;
  ImagePyramid pyr(image, options_.tracker.levels);
  timings_.add("pyramid", t.elapsedMs());
  track(std::move(pyr), image, index, t_ns, exposure);
}

void System::initialise(const cv::Mat& image, size_t index, int64_t t_ns, double exposure) {
  FrameRecord rec;
  rec.index = index;
  rec.t_ns = t_ns;
  frames_.push_back(rec);
  if (!initializer_->started()) {
    ++stats_.init_attempts;
    initializer_->reset(grey8(image));
    pending_.clear();
    pending_.push_back({index, t_ns, image.clone(), exposure});
    return;
  }
  pending_.push_back({index, t_ns, image.clone(), exposure});
  const InitResult res = initializer_->addFrame(grey8(image));
  stats_.init_failure = res.ok ? InitFailure::FirstMapTooSmall : res.failure;
  if (res.ok && bootstrap(res)) {
    ++stats_.initialisations;
    stats_.init_failure = InitFailure::None;
    spdlog::info("initialised at frame {} ({} frames after the first, {} inliers)", index,
                 initializer_->framesSinceFirst(), res.inliers);
    return;
  }
  if (initializer_->framesSinceFirst() >= options_.init.max_frames || needsNewFirstFrame(res.failure)) {
    spdlog::debug("initialisation restarts at frame {}: {}", index, toString(res.failure));
    ++stats_.init_attempts;
    initializer_->reset(grey8(image), true);
    // The frames of the failed attempt wait for a pose: tracked backwards once the map exists.
    for (Pending& p : pending_) {
      if (p.index == index) continue;
      before_init_.push_back(std::move(p));
      if (static_cast<int>(before_init_.size()) > options_.backfill_frames) before_init_.pop_front();
    }
    pending_.clear();
    pending_.push_back({index, t_ns, image.clone(), exposure});
  }
}

std::vector<Keyframe*> System::window() { return window_; }

PinholeCamera System::camera() const { return cam_.withFocalScale(std::exp(focal_log_scale_)); }

std::optional<double> System::visibleShare(const Keyframe& k, const SE3& T_new_world, size_t stride, double border) const {
  const SE3 T_nk = T_new_world * k.T_world_cam;
  const PinholeCamera cam = camera();
  int seen = 0, n = 0;
  for (size_t j = 0; j < k.points.size(); j += stride) {
    const MapPoint& p = k.points[j];
    if (p.outlier) continue;
    ++n;
    const Vec3 X = T_nk * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
    if (X.z() > 1e-3 && cam.inImage(cam.project(X), border)) ++seen;
  }
  if (n == 0) return std::nullopt;
  return static_cast<double>(seen) / n;
}

FrameRecord* System::recordOf(size_t index) {
  for (auto it = frames_.rbegin(); it != frames_.rend(); ++it)
    if (it->index == index) return &*it;
  return nullptr;
}

void System::updateWindow(const Keyframe& newest) {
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

std::vector<Keyframe*> System::covisible(const Keyframe& newest, const std::vector<Keyframe*>& temporal) {
  std::vector<std::pair<double, Keyframe*>> scored;
  if (options_.covisible_keyframes == 0) return {};
  const SE3 T_new_world = newest.T_world_cam.inverse();
  const Vec3 dir_new = newest.T_world_cam.rotation().col(2);
  for (size_t i = 0; i < map_.size(); ++i) {
    Keyframe& k = map_.keyframe(i);
    if (k.segment != segment_ || k.points.empty()) continue;
    if (std::find(temporal.begin(), temporal.end(), &k) != temporal.end()) continue;
    if (k.T_world_cam.rotation().col(2).dot(dir_new) < 0.5) continue;  // more than 60 degrees apart
    const double ratio = visibleShare(k, T_new_world, 4, 8).value_or(0.0);
    if (ratio >= options_.covisible_min_ratio) scored.push_back({ratio, &k});
  }
  std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<Keyframe*> out;
  for (size_t i = 0; i < scored.size() && static_cast<int>(out.size()) < options_.covisible_keyframes; ++i) out.push_back(scored[i].second);
  return out;
}

Keyframe& System::createKeyframe(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure,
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

void System::selectCandidates(Keyframe& kf, const cv::Mat& image) {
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

void System::traceAndActivate(Keyframe& target, int min_traces) {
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

void System::optimiseWindow() {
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
  const std::vector<Keyframe*> cov = covisible(*win.back(), win);
  for (Keyframe* k : cov) {
    k->fixed = true;
    win.push_back(k);
  }
  // Anchors: the newest keyframes that left the window (and are not covisible ones), fixed, as
  // targets of the window's points only (their own points stay out, as DSM keeps old keyframes
  // as fixed targets): the window's scale is held by several fixed poses along the path just
  // behind it. (With their points in the BA too: KITTI backwards worse, and slower.)
  int n_anchor = 0;
  for (size_t i = map_.size(); i-- > 0 && n_anchor < options_.anchor_keyframes;) {
    Keyframe& k = map_.keyframe(i);
    if (k.segment != segment_) break;
    if (std::find(win.begin(), win.end(), &k) != win.end()) continue;
    k.fixed = true;
    win.push_back(&k);
    ++n_anchor;
  }
  for (Keyframe* k : win) {
    if (k->dormant()) k->pyramid = ImagePyramid(k->image, options_.tracker.levels);  // re-enters the window
    k->last_used = map_.size();
  }
  if (ba_hook_) ba_hook_(win, static_cast<size_t>(n_anchor));
  const BundleAdjustmentReport rep =
      bundleAdjust(win, cam_, options_.ba, static_cast<size_t>(n_anchor), options_.ba.focal_prior > 0 ? &focal_log_scale_ : nullptr);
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
    auto& ps = k->points;
    ps.erase(std::remove_if(ps.begin(), ps.end(), [](const MapPoint& p) { return p.outlier; }), ps.end());
  }
  timings_.add("ba", t.elapsedMs());
}

void System::addToPlaceDatabase(Keyframe& kf, const std::vector<Keyframe*>& near) {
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

std::unique_ptr<Tracker> System::makeTracker(Keyframe& ref, const std::vector<Keyframe*>* covisible_of_ref) {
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
  tracker->setReference(&ref.pyramid, pts);
  return tracker;
}

bool System::bootstrap(const InitResult& init) {
  const size_t map_size_before = map_.size();
  const Pending& first = pending_.front();
  const Pending& cur = pending_.back();
  const SE3 T_world_first = anchor_T_world_cam_.value_or(SE3());
  Keyframe& kf0 = createKeyframe(ImagePyramid(first.image, options_.tracker.levels), first.image, first.index, first.t_ns,
                                 first.exposure, T_world_first, AffineLight());
  selectCandidates(kf0, first.image);
  Keyframe& kf1 = createKeyframe(ImagePyramid(cur.image, options_.tracker.levels), cur.image, cur.index, cur.t_ns,
                                 cur.exposure, T_world_first * init.T_cur_first.inverse(), AffineLight());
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
    return false;
  }
  optimiseWindow();
  // Normalise the scale: median inverse depth of the first keyframe's points = 1 (only for the
  // first segment; later segments keep the scale of the anchor as it is).
  selectCandidates(kf1, cur.image);
  if (vocabulary_) {
    addToPlaceDatabase(kf0, {&kf0, &kf1});
    addToPlaceDatabase(kf1, {&kf0, &kf1});
  }
  state_ = State::Tracking;
  lost_segment_ = -1;  // a new segment has its own map now
  reloc_candidate_.reset();
  tracker_ = makeTracker(kf1);
  ref_ptr_ = &kf1;
  first_rmse_ = 0;
  // Frames between the two keyframes: track them against the new reference, from the newest
  // back, each starting from the interpolated pose and from its newer neighbour's result.
  const SE3 T_ref_world = kf1.T_world_cam.inverse();
  std::optional<SE3> T_ref_next;  // pose (ref <- cam) of the newer neighbour, when tracked
  for (size_t i = pending_.size(); i-- > 0;) {
    const Pending& p = pending_[i];
    FrameRecord* rec = recordOf(p.index);
    if (!rec) continue;
    if (i == 0 || i + 1 == pending_.size()) {
      rec->tracked = true;
      rec->ref_kf = i == 0 ? kf0.id : kf1.id;
      rec->T_ref_cam = SE3();
      if (i + 1 == pending_.size()) T_ref_next = SE3();
      continue;
    }
    const double u = static_cast<double>(i) / static_cast<double>(pending_.size() - 1);
    const SE3 T_world_guess = SE3::interpolate(kf0.T_world_cam, kf1.T_world_cam, u);
    const ImagePyramid pyr(p.image, options_.tracker.levels);
    TrackResult best = tracker_->track(pyr, T_ref_world * T_world_guess, 0.0, 0.0);
    if (T_ref_next) {
      const TrackResult chained = tracker_->track(pyr, T_ref_next->inverse(), 0.0, 0.0);
      if (chained.ok && (!best.ok || chained.rmse < best.rmse)) best = chained;
    }
    if (best.ok) {
      rec->tracked = true;
      rec->ref_kf = kf1.id;
      rec->T_ref_cam = best.T_cur_ref.inverse();
      T_ref_next = rec->T_ref_cam;
    } else {
      spdlog::debug("frame {} between the initial keyframes could not be tracked", p.index);
    }
  }
  // Frames of earlier, failed attempts (the camera hardly moved yet): tracked backwards from the
  // first keyframe, each from its newer neighbour's pose, until one fails.
  if (!before_init_.empty()) {
    const std::unique_ptr<Tracker> back = makeTracker(kf0);
    SE3 T_guess;  // T_cam_kf0 of the newer neighbour (kf0 itself first)
    int n_ok = 0;
    for (auto it = before_init_.rbegin(); it != before_init_.rend(); ++it) {
      FrameRecord* rec = recordOf(it->index);
      if (!rec || rec->tracked) continue;
      const TrackResult tr = back->track(ImagePyramid(it->image, options_.tracker.levels), T_guess, 0.0, 0.0);
      if (!tr.ok) break;
      rec->tracked = true;
      rec->ref_kf = kf0.id;
      rec->T_ref_cam = tr.T_cur_ref.inverse();
      T_guess = tr.T_cur_ref;
      ++n_ok;
    }
    spdlog::info("{} of {} frames before the initialisation tracked backwards", n_ok, before_init_.size());
    before_init_.clear();
  }
  stats_.frames_tracked = static_cast<int>(std::count_if(frames_.begin(), frames_.end(), [](const FrameRecord& f) { return f.tracked; }));
  // The previous frame, assuming constant motion from the first keyframe to the second.
  const double n_steps = static_cast<double>(std::max<size_t>(2, pending_.size()) - 1);
  pending_.clear();
  T_last_ref_ = SE3();
  T_prev_ref_ = SE3::exp((kf0.T_world_cam.inverse() * kf1.T_world_cam).log() / n_steps);
  recent_rmse_ = 0;
  last_index_ = kf1.frame_index;
  prev_index_ = kf1.frame_index > 0 ? kf1.frame_index - 1 : kf1.frame_index + 1;  // one frame back, either play direction
  last_a_ = last_b_ = 0;
  return true;
}

const char* toString(TrackHypothesis h) {
  switch (h) {
    case TrackHypothesis::ConstantVelocity: return "constant_velocity";
    case TrackHypothesis::NoMotion: return "no_motion";
    case TrackHypothesis::HalfMotion: return "half_motion";
    case TrackHypothesis::DoubleMotion: return "double_motion";
    case TrackHypothesis::RotatedGuess: return "rotated_guess";
    case TrackHypothesis::LargerMotion: return "larger_motion";
    case TrackHypothesis::Relocalised: return "relocalised";
  }
  return "unknown";
}

SE3 System::lastMotionOver(double frames) const {
  // The last motion (cur_from_prev, in ref frame terms) spans the gap between the last two
  // tracked frames, which frames dropped upstream (--realtime) make longer than one.
  const double gap_last = std::abs(static_cast<double>(last_index_) - static_cast<double>(prev_index_));
  return motionOver(T_last_ref_ * T_prev_ref_.inverse(), gap_last, frames);
}

TrackResult System::trackWithHypotheses(const ImagePyramid& pyr, size_t index, TrackHypothesis* winner) {
  TrackHypothesis won = TrackHypothesis::ConstantVelocity;
  // Motion hypotheses relative to the reference: constant velocity, none, half, double; the
  // constant velocity over the frames since the last tracked one (more than one when frames were
  // dropped).
  const double gap_now = std::abs(static_cast<double>(index) - static_cast<double>(last_index_));
  const SE3 vel = gap_now >= 1 ? lastMotionOver(gap_now) : T_last_ref_ * T_prev_ref_.inverse();
  std::vector<SE3> hyps;
  hyps.push_back(vel * T_last_ref_);
  hyps.push_back(T_last_ref_);
  hyps.push_back(SE3::exp(0.5 * vel.log()) * T_last_ref_);
  hyps.push_back(SE3::exp(2.0 * vel.log()) * T_last_ref_);
  TrackResult best;
  best.rmse = 1e9;
  for (size_t h = 0; h < hyps.size(); ++h) {
    const TrackResult r = tracker_->track(pyr, hyps[h], last_a_, last_b_);
    if (r.ok && r.rmse < best.rmse) {
      best = r;
      won = static_cast<TrackHypothesis>(h);
    }
    // The first hypothesis is usually right: stop when it is clearly good.
    if (best.ok && best.rmse < 1.5 * std::max(first_rmse_, 3.0)) break;
  }
  if (!best.ok) {
    // Small rotations around the constant-velocity guess.
    for (const SE3& start : rotatedAround(hyps[0], 0.02)) {
      if (best.ok) break;
      const TrackResult r = tracker_->track(pyr, start, last_a_, last_b_);
      if (r.ok && r.rmse < best.rmse) {
        best = r;
        won = TrackHypothesis::RotatedGuess;
      }
    }
  }
  // No fit, or one far worse than the recent frames' (a wrong minimum more often than a hard
  // frame: a jerk, or frames lost upstream): try larger motions; if nothing fits plausibly, the
  // frame is lost (reported, then relocalised or re-initialised) rather than tracked wrong.
  const double plausible = options_.tracker_max_rmse_growth * std::max(recent_rmse_, 3.0);
  if (options_.tracker_max_rmse_growth > 0 && recent_rmse_ > 0 && (!best.ok || best.rmse > plausible)) {
    for (double m : {3.0, 4.0, 6.0}) {
      const TrackResult r = tracker_->track(pyr, SE3::exp(m * vel.log()) * T_last_ref_, last_a_, last_b_);
      if (r.ok && r.rmse < best.rmse) {
        best = r;
        won = TrackHypothesis::LargerMotion;
      }
    }
    if (best.ok && best.rmse > plausible) {
      spdlog::debug("frame {}: best fit rmse {:.2f} is implausible (recent {:.2f}): lost", index, best.rmse, recent_rmse_);
      best.ok = false;
    }
  }
  // A fit that explains few of the reference points still in view (a wrong minimum, more often
  // than a hard frame: seen on subsampled real sequences, where the image moves far between
  // frames) is tried again from more starts: rotations of 1.1 and 2.9 degrees about each axis
  // around the constant-velocity guess, and 1.5 and 3 times the last motion. The fit that
  // explains the most of the visible points is kept.
  if (options_.tracker_min_explained > 0 && best.ok && recent_rmse_ > 0 && explainedShare(best) < options_.tracker_min_explained) {
    std::vector<SE3> starts = rotatedAround(hyps[0], 0.02);
    for (const SE3& start : rotatedAround(hyps[0], 0.05)) starts.push_back(start);
    const size_t n_rotated = starts.size();
    for (double m : {1.5, 3.0}) starts.push_back(SE3::exp(m * vel.log()) * T_last_ref_);
    const double before = explainedShare(best);
    const int w = keepMostExplaining(*tracker_, pyr, starts, last_a_, last_b_, 0.02, best);
    if (w >= 0) won = static_cast<size_t>(w) < n_rotated ? TrackHypothesis::RotatedGuess : TrackHypothesis::LargerMotion;
    spdlog::debug("frame {}: the fit explained {:.2f} of the visible points, {:.2f} after more starts", index, before,
                  explainedShare(best));
  }
  if (winner) *winner = won;
  return best;
}

bool System::relocalise(const ImagePyramid& pyr, size_t index) {
  if (!tracker_ || !ref_ptr_ || ref_ptr_->segment != lost_segment_) return false;
  // A frame after a loss is aligned to the lost reference from where the camera was last and
  // from the last motion continued over the frames missed (and half of it). A fit is only a
  // candidate: the next frame, tracked from it, must fit too and have moved plausibly (a
  // resumed map that is wrong would be a silently wrong trajectory; a new segment is only a gap).
  // The tracker's own inlier share counts the reference points that left the view (after a gap
  // many have), so the fit is judged here: residual, a fifth of the points within the cutoff,
  // a believable brightness change.
  const double max_rmse = 2.5 * std::max(first_rmse_, 3.0);
  auto fits = [&](const TrackResult& r) {
    return r.T_cur_ref.isFinite() && r.points >= 100 && r.rmse <= max_rmse && r.inlier_ratio >= 0.2 &&
           std::abs(r.a) < options_.tracker.max_affine_a;
  };
  const SE3 vel = lastMotionOver(1.0);  // the last motion per frame
  auto trackFrom = [&](const SE3& start, double a, double b) {
    TrackResult r = tracker_->track(pyr, start, a, b);
    if (r.rmse < 1e8) r = tracker_->track(pyr, r.T_cur_ref, r.a, r.b);  // a far start converges in two rounds
    return r;
  };
  if (reloc_candidate_) {
    const RelocCandidate c = *reloc_candidate_;
    reloc_candidate_.reset();
    if (c.index + 1 == index) {
      const TrackResult r = trackFrom(c.fit.T_cur_ref, c.fit.a, c.fit.b);
      const SE3 step = r.T_cur_ref * c.fit.T_cur_ref.inverse();
      const double max_step_m = 3.0 * vel.translation().norm() + 1e-3 * (1.0 + c.fit.T_cur_ref.translation().norm());
      const double max_step_rad = 3.0 * so3Log(vel.quat()).norm() + 2.0 * M_PI / 180.0;
      spdlog::debug("relocalise frame {} (confirming {}): fits {} rmse {:.2f} (max {:.2f}) step {:.4f} (max {:.4f}), {:.2f} deg (max {:.2f})",
                    index, c.index, fits(r), r.rmse, max_rmse, step.translation().norm(), max_step_m,
                    so3Log(step.quat()).norm() * 180 / M_PI, max_step_rad * 180 / M_PI);
      if (fits(r) && step.translation().norm() <= max_step_m && so3Log(step.quat()).norm() <= max_step_rad) {
        spdlog::info("relocalised at frame {} against keyframe {} ({} frames after the loss): the map goes on", c.index,
                     ref_ptr_->id, frames_since_loss_ - 1);
        ++stats_.relocalisations;
        stats_.init_failure = InitFailure::None;
        segment_ = lost_segment_;
        lost_segment_ = -1;
        anchor_T_world_cam_.reset();
        state_ = State::Tracking;
        pending_.clear();
        before_init_.clear();
        // The candidate frame gets its pose; the motion model goes on from the two frames.
        if (FrameRecord* rec = recordOf(c.index); rec && !rec->tracked) {
          rec->setFit(ref_ptr_->id, c.fit, TrackHypothesis::Relocalised);
          ++stats_.frames_tracked;
        }
        T_prev_ref_ = c.fit.T_cur_ref;
        T_last_ref_ = c.fit.T_cur_ref;
        prev_index_ = c.index;
        last_index_ = c.index;
        last_a_ = c.fit.a;
        last_b_ = c.fit.b;
        resume_result_ = r;
        return true;
      }
    }
  }
  // Frames since the last tracked one (by index: frames dropped upstream count too).
  const double k = std::max(1.0, std::abs(static_cast<double>(index) - static_cast<double>(last_index_)));
  TrackResult best;
  best.rmse = 1e9;
  for (const SE3& h : {T_last_ref_, SE3::exp(k * vel.log()) * T_last_ref_, SE3::exp(0.5 * k * vel.log()) * T_last_ref_}) {
    const TrackResult r = trackFrom(h, last_a_, last_b_);
    spdlog::debug("relocalise frame {}: fits {} rmse {:.2f} (max {:.2f}) inliers {:.2f}", index, fits(r), r.rmse, max_rmse, r.inlier_ratio);
    if (fits(r) && r.rmse < best.rmse) best = r;
  }
  if (best.rmse < 1e8) reloc_candidate_ = RelocCandidate{index, best};
  return false;
}

void System::track(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure) {
  adoptReference();
  Timer timer;
  FrameRecord rec;
  rec.index = index;
  rec.t_ns = t_ns;
  // Right after a relocalisation the frame's pose is the confirmed fit, and it becomes a
  // keyframe: the old reference's points are leaving the view.
  const bool resumed = resume_result_.has_value();
  TrackHypothesis hypothesis = TrackHypothesis::Relocalised;
  TrackResult best = resumed ? *resume_result_ : trackWithHypotheses(pyr, index, &hypothesis);
  if (resumed) best.ok = true;
  resume_result_.reset();
  if (!best.ok) {
    // The mapper may be finishing a newer keyframe: wait for it and try against that one.
    bool newer = false;
    {
      std::lock_guard<std::mutex> lock(job_mutex_);
      newer = mapper_busy_ || published_.has_value();
    }
    if (newer) {
      waitMappingIdle();
      adoptReference();
      best = trackWithHypotheses(pyr, index, &hypothesis);
    }
  }
  Keyframe& ref = *ref_ptr_;
  timings_.add("track", timer.elapsedMs());
  if (!best.ok) {
    ++stats_.lost;
    spdlog::warn("tracking lost at frame {}: re-initialising", index);
    waitMappingIdle();
    {
      // A keyframe mapped meanwhile is dropped with the segment's tracking reference.
      std::lock_guard<std::mutex> lock(job_mutex_);
      published_.reset();
    }
    frames_.push_back(rec);
    // Start a new segment anchored at the last good pose (unless a later frame fits the old map
    // again: relocalise()).
    anchor_T_world_cam_ = ref.T_world_cam * T_last_ref_.inverse();
    lost_segment_ = options_.relocalise_frames > 0 && tracker_ ? segment_ : -1;
    frames_since_loss_ = 0;
    ++segment_;
    for (size_t i = 0; i < map_.size(); ++i) map_.keyframe(i).fixed = true;
    state_ = State::Initialising;
    ++stats_.init_attempts;
    stats_.init_failure = InitFailure::TrackingLost;
    initializer_->reset(grey8(image));
    before_init_.clear();
    pending_.clear();
    pending_.push_back({index, t_ns, image.clone(), exposure});
    return;
  }
  if (first_rmse_ == 0) first_rmse_ = best.rmse;
  rec.setFit(ref_ptr_->id, best, hypothesis);
  frames_.push_back(rec);
  ++stats_.frames_tracked;
  T_prev_ref_ = T_last_ref_;
  T_last_ref_ = best.T_cur_ref;
  prev_index_ = last_index_;
  last_index_ = index;
  recent_rmse_ = recent_rmse_ > 0 ? 0.8 * recent_rmse_ + 0.2 * best.rmse : best.rmse;
  last_a_ = best.a;
  last_b_ = best.b;

  // Keyframe decision.
  const double dt = std::abs(nsToSec(t_ns) - nsToSec(ref.t_ns));
  const KeyframeOptions& ko = options_.keyframe;
  const KeyframeDecision kd = decideKeyframe(best, ko, cam_.width + cam_.height, first_rmse_, dt);
  if (!resumed && !kd.wanted) {
    deferred_ = 0;
    return;
  }
  spdlog::debug("keyframe wanted at frame {}: flow_t {:.1f} flow_rt {:.1f} a {:.3f} rmse {:.2f} (first {:.2f}) inliers {:.2f} of "
                "visible {:.2f} dt {:.2f}{}", index, best.flow_t, best.flow_rt, best.a, best.rmse, first_rmse_, best.inlier_ratio,
                best.visible_ratio, dt, kd.urgent ? " (urgent)" : "");
  {
    std::unique_lock<std::mutex> lock(job_mutex_);
    if (mapper_busy_) {
      // The mapper is still on the last keyframe. Usually tracking goes on against the current
      // reference and asks again next frame; it waits when the keyframe is urgent (the view
      // moved far, the reference's points are leaving it, or the reference no longer explains
      // the points still in view: two frames against a stale reference there let the tracking
      // drift to another motion, as on the desk sequence when the mapper ran slower), or when
      // it has been put off for max_deferred_frames already (a mapper that is always a little
      // behind would otherwise space the keyframes out without bound).
      if (!kd.urgent && deferred_ < ko.max_deferred_frames) {
        ++deferred_;
        return;
      }
      Timer tw;
      job_cv_.wait(lock, [this] { return !mapper_busy_; });
      timings_.add("wait_mapper", tw.elapsedMs());
    }
  }
  deferred_ = 0;
  frames_.back().keyframe = true;
  KeyframeJob job;
  job.light.a = ref.light.a + best.a - std::log(exposure / ref.exposure);
  job.light.b = best.b + std::exp(best.a) * ref.light.b;
  job.T_world_cam = ref.T_world_cam * best.T_cur_ref.inverse();
  job.pyr = std::move(pyr);
  job.image = image;
  job.index = index;
  job.t_ns = t_ns;
  job.exposure = exposure;
  job.frame_record = frames_.size() - 1;
  if (!options_.mapping_thread) {
    mapKeyframe(std::move(job));
    adoptReference();
    return;
  }
  {
    std::lock_guard<std::mutex> lock(job_mutex_);
    mapper_busy_ = true;
    job_ = std::move(job);
  }
  job_cv_.notify_all();
}

void System::mapKeyframe(KeyframeJob job) {
  Timer tk;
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
      // Dormant: not in a BA for dormant_after keyframes, and not one of the newest three (the
      // tracking thread may still be using the previous reference's pyramid).
      if (options_.dormant_after > 0 && !k.dormant() && i + 3 < map_.size() &&
          map_.size() - k.last_used >= static_cast<size_t>(options_.dormant_after))
        k.pyramid = ImagePyramid();
    }
  }
  // The covisible keyframes of the new keyframe after its BA: for the place database and the
  // new tracking reference (the same window and poses for both).
  const std::vector<Keyframe*> cov = covisible(kf, win);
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
  {
    std::lock_guard<std::mutex> lock(job_mutex_);
    published_ = std::move(up);
  }
  timings_.add("keyframe", tk.elapsedMs());
}

}  // namespace dsmloop
