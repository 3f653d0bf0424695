#include "dsmloop/view/live_view.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "dsmloop/util/timer.h"

namespace dsmloop::view {

LiveView::LiveView(const LiveViewOptions& options)
    : options_(options), server_(options.server), next_(std::chrono::steady_clock::now()) {
  encoder_ = std::thread([this] { encoderLoop(); });
}

LiveView::~LiveView() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (encoder_.joinable()) encoder_.join();
  server_.stop();
}

void LiveView::started(System& system, const PinholeCamera& camera, const std::string& dataset) {
  title_ = dataset;
  ViewScene s;
  s.title = title_;
  s.camera = camera;
  s.finished = false;
  s.frame_index = 0;
  s.ground_truth_note = "live run: the ground truth is drawn by dsmloop view OUT_DIR afterwards";
  server_.publish(sceneToJson(s));
  ++published_;
}

std::vector<LiveView::FrameRef> LiveView::frameRefs(const System& system) {
  // The tracker's records: this (the run's) thread is the one that writes them.
  std::vector<FrameRef> out;
  out.reserve(system.frames().size());
  for (const FrameRecord& r : system.frames())
    if (r.tracked && r.ref_kf >= 0) out.push_back({r.t_ns, r.ref_kf, r.T_ref_cam});
  return out;
}

void LiveView::frameDone(System& system, size_t frames_done) {
  const auto now = std::chrono::steady_clock::now();
  if (now < next_) return;
  if (in_flight_.exchange(true)) {
    ++dropped_;
    return;
  }
  // At most max_share of a core: the next one waits cost / share.
  const double wait = std::max(options_.interval_s, cost_s_.load() / std::max(options_.max_share, 1e-3));
  next_ = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(wait));
  std::vector<FrameRef> frames = frameRefs(system);
  std::vector<Eigen::Vector3f> tracked = system.trackedPoints();
  const System* sys = &system;
  system.runWhenMapperIdle([this, sys, frames = std::move(frames), tracked = std::move(tracked), frames_done]() {
    Timer t;
    ViewScene s = snapshot(*sys, frames, tracked, static_cast<int64_t>(frames_done), false);
    cost_s_ = t.elapsedMs() * 1e-3;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_ = std::move(s);
    }
    cv_.notify_all();
  });
}

void LiveView::finished(System& system) {
  // After finish(): nothing else touches the map. The last scene, in this thread.
  {
    // finish() has run the last snapshot asked for: wait until the encoder has published it, so
    // that the final scene is the last one.
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [this] { return !pending_.has_value() && !in_flight_; });
  }
  const ViewScene s = snapshot(system, frameRefs(system), system.trackedPoints(), static_cast<int64_t>(system.frames().size()), true);
  server_.publish(sceneToJson(s));
  ++published_;
}

ViewScene LiveView::snapshot(const System& system, const std::vector<FrameRef>& frames, const std::vector<Eigen::Vector3f>& tracked,
                             int64_t frames_done, bool finished) const {
  ViewScene s;
  s.title = title_;
  s.finished = finished;
  s.frame_index = frames_done - 1;
  s.ground_truth_note = finished ? "run ended: dsmloop view OUT_DIR draws the ground truth too"
                                 : "live run: dsmloop view OUT_DIR draws the ground truth afterwards";
  const Map& map = system.map();
  std::lock_guard<std::mutex> lock(map.mutex());
  const PinholeCamera cam = system.camera();
  s.camera = cam;
  size_t n = 0;
  for (size_t i = 0; i < map.size(); ++i) n += map.keyframe(i).points.size();
  s.points.reserve(n);
  s.grey.reserve(n);
  for (size_t i = 0; i < map.size(); ++i) {
    const Keyframe& k = map.keyframe(i);
    s.keyframes.push_back(k.t_ns, k.T_world_cam);
    appendKeyframePoints(k, cam, s);
  }
  // Keyframe ids are their indices in the map.
  for (const int id : system.windowKeyframes())
    if (id >= 0 && static_cast<size_t>(id) < map.size()) s.window.push_back(id);
  for (const int id : system.covisibleKeyframes())
    if (id >= 0 && static_cast<size_t>(id) < map.size()) s.covisible.push_back(id);
  for (const FrameRef& f : frames)
    if (static_cast<size_t>(f.ref_kf) < map.size()) s.trajectory.push_back(f.t_ns, map.keyframe(static_cast<size_t>(f.ref_kf)).T_world_cam * f.T_ref_cam);
  if (!s.trajectory.empty()) {
    s.current = s.trajectory.T_world_cam.back();
    s.tracked.reserve(tracked.size());
    const Eigen::Matrix3f R = s.current->rotation().cast<float>();
    const Eigen::Vector3f t = s.current->translation().cast<float>();
    for (const Eigen::Vector3f& p : tracked) s.tracked.push_back(R * p + t);
  }
  // The map's loops: a loaded map's too (--load-map).
  for (const auto& [q, m] : system.acceptedLoops())
    if (q >= 0 && m >= 0 && static_cast<size_t>(q) < map.size() && static_cast<size_t>(m) < map.size()) s.loops.emplace_back(q, m);
  return s;
}

void LiveView::encoderLoop() {
  while (true) {
    ViewScene s;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [this] { return stop_ || pending_.has_value(); });
      if (!pending_) return;  // stopped
      s = std::move(*pending_);
      pending_.reset();
    }
    cv_.notify_all();
    Timer t;
    server_.publish(sceneToJson(s));
    cost_s_ = cost_s_.load() + t.elapsedMs() * 1e-3;
    ++published_;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      in_flight_ = false;
    }
    cv_.notify_all();
  }
}

}  // namespace dsmloop::view
