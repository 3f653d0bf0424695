#include "dsmloop/system/frame_tracker.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "dsmloop/io/trajectory.h"
#include "dsmloop/system/motion_model.h"
#include "dsmloop/system/window_mapper.h"
#include "grey8.h"

namespace dsmloop {

FrameTracker::FrameTracker(const PinholeCamera& camera, const SystemOptions& options, KeyframeHandoff& handoff, WindowMapper& mapper,
                           SystemStats& stats, StageTimings& timings)
    : cam_(camera), options_(options), handoff_(handoff), mapper_(mapper), stats_(stats), timings_(timings) {
  tracker_ = std::make_unique<Tracker>(cam_, options_.tracker);
  initializer_ = std::make_unique<Initializer>(cam_, options_.init);
}

std::vector<Eigen::Vector3f> FrameTracker::latestTrackedPoints() const {
  if (frames_.empty() || !tracker_ || !ref_ptr_) return {};
  const FrameRecord& r = frames_.back();
  if (!r.tracked) return {};
  // Against the reference it was tracked against, or the keyframe it became (adopted since).
  if (r.ref_kf == ref_ptr_->id) return tracker_->pointsInView(r.T_ref_cam.inverse());
  if (r.keyframe && ref_ptr_->frame_index == r.index) return tracker_->pointsInView(SE3());
  return {};
}

std::optional<SE3> FrameTracker::adoptReference() {
  std::optional<ReferenceUpdate> up = handoff_.takePublished();
  if (!up) return std::nullopt;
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
  return T_old_new;
}

void FrameTracker::skipFrame(size_t index, int64_t t_ns) {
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
}  // namespace

std::optional<KeyframeJob> FrameTracker::addFrame(size_t index, int64_t t_ns, const cv::Mat& image, double exposure_ms) {
  if (image.empty() || image.channels() != 1 || (image.type() != CV_8U && image.type() != CV_32F))
    throw std::invalid_argument("FrameTracker::addFrame: need a grey 8-bit or float image");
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
        return track(std::move(pyr), image, index, t_ns, exposure);
      }
    }
  }
  if (state_ == State::Initialising) {
    Timer t;
    initialise(image, index, t_ns, exposure);
    timings_.add("initialise", t.elapsedMs());
    return std::nullopt;
  }
  Timer t;
  ImagePyramid pyr(image, options_.tracker.levels);
  timings_.add("pyramid", t.elapsedMs());
  return track(std::move(pyr), image, index, t_ns, exposure);
}

void FrameTracker::initialise(const cv::Mat& image, size_t index, int64_t t_ns, double exposure) {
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

FrameRecord* FrameTracker::recordOf(size_t index) {
  for (auto it = frames_.rbegin(); it != frames_.rend(); ++it)
    if (it->index == index) return &*it;
  return nullptr;
}

bool FrameTracker::bootstrap(const InitResult& init) {
  const Pending& first = pending_.front();
  const Pending& cur = pending_.back();
  const SE3 T_world_first = anchor_T_world_cam_.value_or(SE3());
  // The first two keyframes are the mapper's work (it is idle: no keyframe job before a map).
  KeyframeJob job0, job1;
  job0.pyr = ImagePyramid(first.image, options_.tracker.levels);
  job0.image = first.image;
  job0.index = first.index;
  job0.t_ns = first.t_ns;
  job0.exposure = first.exposure;
  job0.T_world_cam = T_world_first;
  job0.segment = segment_;
  job1.pyr = ImagePyramid(cur.image, options_.tracker.levels);
  job1.image = cur.image;
  job1.index = cur.index;
  job1.t_ns = cur.t_ns;
  job1.exposure = cur.exposure;
  job1.T_world_cam = T_world_first * init.T_cur_first.inverse();
  job1.segment = segment_;
  const std::optional<std::pair<Keyframe*, Keyframe*>> kfs = mapper_.initialMap(std::move(job0), std::move(job1), init);
  if (!kfs) return false;
  Keyframe& kf0 = *kfs->first;
  Keyframe& kf1 = *kfs->second;
  state_ = State::Tracking;
  lost_segment_ = -1;  // a new segment has its own map now
  reloc_candidate_.reset();
  tracker_ = mapper_.makeTracker(kf1);
  ref_ptr_ = &kf1;
  first_rmse_ = 0;
  // Frames between the two keyframes: each is tracked against both, against the first from the
  // oldest on and against the second from the newest back, each from the pose interpolated
  // between the keyframes and from its neighbour's result continued at constant velocity. A fit
  // is plausible with an RMSE within tracker_max_rmse_growth of the best fit among these frames
  // and at least tracker_min_explained of the points in view explained; of two plausible fits
  // the nearer keyframe's is kept. A frame that fits neither gets no pose rather than a wrong one
  // (on a fast turn such frames were 23 degrees and 1.6 m off, tracked against the second
  // keyframe alone and accepted).
  const size_t n_between = pending_.size() >= 2 ? pending_.size() - 2 : 0;
  std::vector<TrackResult> fit_first(n_between), fit_second(n_between);
  if (n_between > 0) {
    std::vector<ImagePyramid> pyrs;
    for (size_t k = 0; k < n_between; ++k) pyrs.emplace_back(pending_[k + 1].image, options_.tracker.levels);
    const std::unique_ptr<Tracker> first_tracker = mapper_.makeTracker(kf0);
    // One pass over the frames (oldest first when `forwards`), tracked by `tr` against keyframe
    // `kf`; starts: the interpolated pose and the previous frame's fit continued by its motion
    // (before the first fit: the keyframe itself, T_cur_ref identity).
    auto pass = [&](Tracker& tr, const Keyframe& kf, bool forwards, std::vector<TrackResult>& out) {
      const SE3 T_kf_world = kf.T_world_cam.inverse();
      SE3 last, before_last;  // T_cur_ref of the previous two frames in this pass (the keyframe first)
      bool have_last = true, have_before = false;
      for (size_t step = 0; step < n_between; ++step) {
        const size_t k = forwards ? step : n_between - 1 - step;
        const double u = static_cast<double>(k + 1) / static_cast<double>(pending_.size() - 1);
        const SE3 T_world_guess = SE3::interpolate(kf0.T_world_cam, kf1.T_world_cam, u);
        std::vector<SE3> starts{(T_kf_world * T_world_guess).inverse()};
        if (have_last) starts.push_back(have_before ? last * before_last.inverse() * last : last);
        TrackResult best;
        best.rmse = 1e9;
        for (const SE3& st : starts) {
          const TrackResult r = tr.track(pyrs[k], st, 0.0, 0.0);
          if (r.ok && r.rmse < best.rmse) best = r;
        }
        out[k] = best;
        if (best.ok) {
          before_last = last;
          have_before = have_last;
          last = best.T_cur_ref;
          have_last = true;
        } else {
          have_last = have_before = false;
        }
      }
    };
    pass(*first_tracker, kf0, true, fit_first);
    pass(*tracker_, kf1, false, fit_second);
    // A frame that fitted one keyframe only is tried against the other from that fit (a fast
    // turn defeats the interpolated and the chained starts of one pass, rarely of both).
    const SE3 T_kf1_kf0 = kf1.T_world_cam.inverse() * kf0.T_world_cam;
    for (size_t k = 0; k < n_between; ++k) {
      if (fit_second[k].ok && !fit_first[k].ok) fit_first[k] = first_tracker->track(pyrs[k], fit_second[k].T_cur_ref * T_kf1_kf0, 0.0, 0.0);
      if (fit_first[k].ok && !fit_second[k].ok) fit_second[k] = tracker_->track(pyrs[k], fit_first[k].T_cur_ref * T_kf1_kf0.inverse(), 0.0, 0.0);
    }
  }
  double best_rmse = 1e9;
  for (size_t k = 0; k < n_between; ++k)
    for (const TrackResult* r : {&fit_first[k], &fit_second[k]})
      if (r->ok) best_rmse = std::min(best_rmse, r->rmse);
  // Plausible against a reference RMSE: within tracker_max_rmse_growth of it (at least 3 grey
  // levels), and at least tracker_min_explained of the points in view explained.
  const double growth = std::max(options_.tracker_max_rmse_growth, 1.0);
  auto plausibleAgainst = [&](const TrackResult& r, double ref_rmse) {
    return r.ok && r.rmse <= growth * std::max(ref_rmse, 3.0) && explainedShare(r) >= options_.tracker_min_explained;
  };
  const double max_rmse = growth * std::max(best_rmse, 3.0);
  int refused = 0;
  for (size_t i = 0; i < pending_.size(); ++i) {
    FrameRecord* rec = recordOf(pending_[i].index);
    if (!rec) continue;
    if (i == 0 || i + 1 == pending_.size()) {
      rec->tracked = true;
      rec->ref_kf = i == 0 ? kf0.id : kf1.id;
      rec->T_ref_cam = SE3();
      continue;
    }
    const TrackResult& a = fit_first[i - 1];
    const TrackResult& b = fit_second[i - 1];
    auto fits = [&](const TrackResult& r) { return plausibleAgainst(r, best_rmse); };
    // Both plausible: the nearer keyframe's (the smaller motion; RMSEs against two point sets
    // do not compare).
    const bool use_first = fits(a) && (!fits(b) || 2 * i <= pending_.size() - 1);
    const TrackResult& best = use_first ? a : b;
    const bool plausible = fits(best);
    spdlog::debug("frame {} between the initial keyframes: against the first rmse {:.2f} explained {:.2f}, the second {:.2f} {:.2f} (max rmse {:.2f}): {}",
                  pending_[i].index, a.rmse, explainedShare(a), b.rmse, explainedShare(b), max_rmse, plausible ? (use_first ? "first" : "second") : "no pose");
    if (!plausible) {
      ++refused;
      continue;
    }
    rec->tracked = true;
    rec->ref_kf = use_first ? kf0.id : kf1.id;
    rec->T_ref_cam = best.T_cur_ref.inverse();
  }
  if (refused) spdlog::info("{} of {} frames between the initial keyframes fit neither plausibly: no pose", refused, n_between);
  // Frames of earlier, failed attempts (the camera hardly moved yet): tracked backwards from the
  // first keyframe, each from its newer neighbour's pose, until one fails or is implausible (as
  // above; the first of them sets the RMSE scale when no frame lies between the keyframes).
  if (!before_init_.empty()) {
    const std::unique_ptr<Tracker> back = mapper_.makeTracker(kf0);
    SE3 T_guess;  // T_cam_kf0 of the newer neighbour (kf0 itself first)
    int n_ok = 0;
    double ref_rmse = best_rmse;
    for (auto it = before_init_.rbegin(); it != before_init_.rend(); ++it) {
      FrameRecord* rec = recordOf(it->index);
      if (!rec || rec->tracked) continue;
      const TrackResult tr = back->track(ImagePyramid(it->image, options_.tracker.levels), T_guess, 0.0, 0.0);
      if (!tr.ok) break;
      if (ref_rmse > 1e8) ref_rmse = tr.rmse;
      if (!plausibleAgainst(tr, ref_rmse)) {
        spdlog::debug("frame {} before the initialisation: rmse {:.2f}, explained {:.2f}: implausible, no pose", it->index, tr.rmse,
                      explainedShare(tr));
        break;
      }
      rec->tracked = true;
      rec->ref_kf = kf0.id;
      rec->T_ref_cam = tr.T_cur_ref.inverse();
      T_guess = tr.T_cur_ref;
      ++n_ok;
    }
    spdlog::info("{} of {} frames before the initialisation tracked backwards", n_ok, before_init_.size());
    young_frames_.clear();
    for (const Pending& p : before_init_) young_frames_.push_back({p.index, p.image});
    before_init_.clear();
  } else {
    young_frames_.clear();
  }
  stats_.frames_tracked = static_cast<int>(std::count_if(frames_.begin(), frames_.end(), [](const FrameRecord& f) { return f.tracked; }));
  // The previous frame, assuming constant motion from the first keyframe to the second.
  const double n_steps = static_cast<double>(std::max<size_t>(2, pending_.size()) - 1);
  for (size_t i = 1; i + 1 < pending_.size(); ++i) young_frames_.push_back({pending_[i].index, pending_[i].image});
  young_ = options_.retrack_young_keyframes > 0;
  if (!young_) young_frames_.clear();
  segment_keyframes_ = 2;
  pending_.clear();
  T_last_ref_ = SE3();
  T_prev_ref_ = SE3::exp((kf0.T_world_cam.inverse() * kf1.T_world_cam).log() / n_steps);
  // The first frames after the initialisation are judged as every later one: against the RMSE
  // level of the frames before them, here the first map's own (its BA's final RMS; the first
  // fits on the shared sequences are at 0.8-1.4 times it). Without it the first frame was taken
  // whatever it fitted: after a fast turn one at 2.8 times that level, half its points
  // unexplained and a gain of -0.8, became a keyframe and the map stayed 33 degrees off.
  recent_rmse_ = mapper_.lastBundleAdjustmentRms();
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

SE3 FrameTracker::lastMotionOver(double frames) const {
  // The last motion (cur_from_prev, in ref frame terms) spans the gap between the last two
  // tracked frames, which frames dropped upstream (--realtime) make longer than one.
  const double gap_last = std::abs(static_cast<double>(last_index_) - static_cast<double>(prev_index_));
  return motionOver(T_last_ref_ * T_prev_ref_.inverse(), gap_last, frames);
}

TrackResult FrameTracker::trackWithHypotheses(const ImagePyramid& pyr, size_t index, TrackHypothesis* winner) {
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

void FrameTracker::applyCorrection(const MapCorrection& correction, const std::vector<double>& scale_by_keyframe) {
  auto factor = [&](int id) {
    return id >= 0 && static_cast<size_t>(id) < scale_by_keyframe.size() ? scale_by_keyframe[static_cast<size_t>(id)] : 1.0;
  };
  for (FrameRecord& r : frames_)
    if (r.ref_kf >= 0) r.T_ref_cam.translation() *= factor(r.ref_kf);
  if (ref_ptr_) {
    const double f = factor(ref_ptr_->id);
    T_last_ref_.translation() *= f;
    T_prev_ref_.translation() *= f;
    if (reloc_candidate_) reloc_candidate_->fit.T_cur_ref.translation() *= f;
    if (resume_result_) resume_result_->T_cur_ref.translation() *= f;
    if (anchor_T_world_cam_) {
      // The last good pose (where a new segment starts) moves with the keyframe it came from.
      const Keyframe& ref = *ref_ptr_;
      anchor_T_world_cam_ = (correction.forKeyframe(ref.id, ref.segment) * Sim3(*anchor_T_world_cam_)).se3();
    }
    if (tracker_) tracker_ = mapper_.makeTracker(*ref_ptr_);
  }
  segment_ = correction.mergedSegment(segment_);
  if (lost_segment_ >= 0) lost_segment_ = correction.mergedSegment(lost_segment_);
}

void FrameTracker::finish() {
  if (young_ && !young_frames_.empty() && segment_keyframes_ >= 3) retrackYoungFrames();
  young_ = false;
  young_frames_.clear();
}

void FrameTracker::retrackYoungFrames() {
  const Timer timer;
  young_ = false;
  std::vector<YoungFrame> frames;
  frames.swap(young_frames_);
  std::map<int, std::unique_ptr<ImagePyramid>> released;  // pyramids of dormant references (outlive the trackers)
  std::map<int, std::unique_ptr<Tracker>> trackers;  // by reference keyframe id
  int moved = 0, kept = 0;
  double sum_t = 0, sum_r = 0;
  Map& map = handoff_.map();
  for (const YoungFrame& y : frames) {
    FrameRecord* rec = recordOf(y.index);
    if (!rec || !rec->tracked || rec->keyframe || rec->ref_kf < 0 || static_cast<size_t>(rec->ref_kf) >= map.size()) continue;
    Keyframe& ref = map.keyframe(static_cast<size_t>(rec->ref_kf));
    std::unique_ptr<Tracker>& tr = trackers[ref.id];
    if (!tr) {
      if (ref.pyramid.levels() == 0) {  // released (dormant): a pyramid of the kept image, left as it is in the map
        const cv::Mat img = ref.imageOrDecoded();
        if (img.empty()) continue;
        released[ref.id] = std::make_unique<ImagePyramid>(img, options_.tracker.levels);
      }
      tr = mapper_.makeTracker(ref, nullptr, ref.pyramid.levels() == 0 ? released[ref.id].get() : nullptr);
    }
    const SE3 T_cur_ref = rec->T_ref_cam.inverse();
    const TrackResult r = tr->track(ImagePyramid(y.image, options_.tracker.levels), T_cur_ref, rec->a, 0.0);
    // The new fit must explain the view and stay near the old pose (it starts there: a far
    // minimum is a wrong one, the old pose is kept).
    const SE3 step = r.T_cur_ref * T_cur_ref.inverse();
    const double dt = step.translation().norm(), dr = so3Log(step.quat()).norm();
    const bool near = dt <= 0.5 * T_cur_ref.translation().norm() + 1e-3 && dr <= 2.0 * M_PI / 180.0;
    if (!r.ok || explainedShare(r) < options_.tracker_min_explained || !near) {
      ++kept;
      continue;
    }
    rec->T_ref_cam = r.T_cur_ref.inverse();
    ++moved;
    sum_t += dt;
    sum_r += dr;
  }
  spdlog::debug("young frames tracked again against {} keyframes: {} moved (mean {:.4f} units, {:.3f} deg), {} kept", trackers.size(), moved,
                moved ? sum_t / moved : 0.0, moved ? sum_r / moved * 180 / M_PI : 0.0, kept);
  timings_.add("retrack_young", timer.elapsedMs());
}

bool FrameTracker::relocalise(const ImagePyramid& pyr, size_t index) {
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

std::optional<KeyframeJob> FrameTracker::track(ImagePyramid pyr, const cv::Mat& image, size_t index, int64_t t_ns, double exposure) {
  adoptReference();
  // Threaded mode: only while the mapper happens to be idle. Waiting for it would change which
  // keyframe this frame is tracked against, a perturbation of the timing that alone moved breadth
  // and room renders' results by 1.2-7x; a mapper never idle here leaves them to the end (finish).
  if (young_ && segment_keyframes_ >= options_.retrack_young_keyframes && !handoff_.busyOrPublished()) retrackYoungFrames();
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
    if (handoff_.busyOrPublished()) {
      handoff_.waitIdle();
      adoptReference();
      best = trackWithHypotheses(pyr, index, &hypothesis);
    }
  }
  timings_.add("track", timer.elapsedMs());
  if (!best.ok) {
    ++stats_.lost;
    spdlog::warn("tracking lost at frame {}: re-initialising", index);
    handoff_.waitIdle();
    // A keyframe mapped meanwhile is dropped with the segment's tracking reference.
    handoff_.dropPublished();
    frames_.push_back(rec);
    // Start a new segment anchored at the last good pose (unless a later frame fits the old map
    // again: relocalise()).
    anchor_T_world_cam_ = ref_ptr_->T_world_cam * T_last_ref_.inverse();
    lost_segment_ = options_.relocalise_frames > 0 && tracker_ ? segment_ : -1;
    frames_since_loss_ = 0;
    ++segment_;
    mapper_.fixAllKeyframes();  // the mapper is idle
    // The lost segment's young frames, against its map as it ended (when it has grown at all).
    if (young_ && segment_keyframes_ >= 3) retrackYoungFrames();
    young_ = false;
    young_frames_.clear();
    state_ = State::Initialising;
    ++stats_.init_attempts;
    stats_.init_failure = InitFailure::TrackingLost;
    initializer_->reset(grey8(image));
    before_init_.clear();
    pending_.clear();
    pending_.push_back({index, t_ns, image.clone(), exposure});
    return std::nullopt;
  }
  const KeyframeOptions& ko = options_.keyframe;
  const double image_wh = cam_.width + cam_.height;
  auto ref_age_s = [&] { return std::abs(nsToSec(t_ns) - nsToSec(ref_ptr_->t_ns)); };
  auto decide = [&](const TrackResult& fit) {
    return decideKeyframe(fit, ko, image_wh, first_rmse_ > 0 ? first_rmse_ : fit.rmse, ref_age_s());
  };
  // Threaded mode: the previous keyframe may still be in the mapper, so this fit is against the
  // keyframe before it and a keyframe it asks for is measured from the wrong place (see
  // KeyframeOptions::decide_on_newest). Put off (as with a busy mapper) unless urgent or put off
  // max_deferred_frames already; then tracking waits for the newest keyframe, tracks the frame
  // again against it and decides again.
  bool fit_on_newest = true, put_off = false;
  if (!resumed && ko.decide_on_newest && handoff_.busyOrPublished()) {
    const KeyframeDecision early = decide(best);
    if (early.wanted && !early.urgent && deferred_ < ko.max_deferred_frames) {
      put_off = true;
    } else if (early.wanted) {
      handoff_.waitIdle();
      if (const std::optional<SE3> T_old_new = adoptReference()) {
        TrackHypothesis h2 = TrackHypothesis::ConstantVelocity;
        const TrackResult again = trackWithHypotheses(pyr, index, &h2);
        if (again.ok) {
          best = again;
          hypothesis = h2;
        } else {
          // Keep the fit, re-expressed against the new reference; no keyframe from it.
          best.T_cur_ref = best.T_cur_ref * *T_old_new;
          best.a = 0;
          best.b = 0;
          fit_on_newest = false;
        }
      }
    }
  }
  Keyframe& ref = *ref_ptr_;
  if (first_rmse_ == 0) first_rmse_ = best.rmse;
  rec.setFit(ref_ptr_->id, best, hypothesis);
  frames_.push_back(rec);
  ++stats_.frames_tracked;
  if (young_) young_frames_.push_back({index, image.clone()});  // the caller may reuse its buffer
  T_prev_ref_ = T_last_ref_;
  T_last_ref_ = best.T_cur_ref;
  prev_index_ = last_index_;
  last_index_ = index;
  recent_rmse_ = recent_rmse_ > 0 ? 0.8 * recent_rmse_ + 0.2 * best.rmse : best.rmse;
  last_a_ = best.a;
  last_b_ = best.b;

  // Keyframe decision.
  const double dt = ref_age_s();
  const KeyframeDecision kd = decide(best);  // first_rmse_ is set by now
  if (!resumed && !kd.wanted) {
    deferred_ = 0;
    return std::nullopt;
  }
  if (!resumed && put_off) {
    ++deferred_;
    return std::nullopt;
  }
  if (!resumed && !fit_on_newest) return std::nullopt;  // no keyframe from a fit against an older reference
  spdlog::debug("keyframe wanted at frame {}: flow_t {:.1f} flow_rt {:.1f} a {:.3f} rmse {:.2f} (first {:.2f}) inliers {:.2f} of "
                "visible {:.2f} dt {:.2f}{}", index, best.flow_t, best.flow_rt, best.a, best.rmse, first_rmse_, best.inlier_ratio,
                best.visible_ratio, dt, kd.urgent ? " (urgent)" : "");
  // If the mapper is still on the last keyframe: usually tracking goes on against the current
  // reference and asks again next frame; it waits when the keyframe is urgent (the view moved
  // far, the reference's points are leaving it, or the reference no longer explains the points
  // still in view: two frames against a stale reference there let the tracking drift to another
  // motion, as on the desk sequence when the mapper ran slower), or when it has been put off for
  // max_deferred_frames already (a mapper that is always a little behind would otherwise space
  // the keyframes out without bound).
  if (!handoff_.readyForJob(!kd.urgent && deferred_ < ko.max_deferred_frames, timings_)) {
    ++deferred_;
    return std::nullopt;
  }
  deferred_ = 0;
  frames_.back().keyframe = true;
  ++segment_keyframes_;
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
  job.segment = segment_;
  return job;
}

}  // namespace dsmloop
