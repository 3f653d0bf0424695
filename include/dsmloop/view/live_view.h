#pragma once
// `dsmloop run --view`: the viewer's server fed from a running System (docs/view.md). Between
// frames (the run's thread) it asks for a snapshot at most every `interval_s`; the snapshot is
// taken with the map quiescent (System::runWhenMapperIdle: in the mapping thread between two
// keyframe jobs) and only copies numbers; a thread of its own encodes and publishes it. While one
// snapshot is on its way the next is dropped, and the interval grows with what a snapshot costs
// (at most `max_share` of one core), so the view never makes tracking wait.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "dsmloop/system/runner.h"
#include "dsmloop/view/scene.h"
#include "dsmloop/view/server.h"

namespace dsmloop::view {

struct LiveViewOptions {
  ServerOptions server;
  double interval_s = 0.5;   ///< at most this often
  double max_share = 0.05;   ///< of one core, for snapshot + encoding (the interval grows beyond)
};

class LiveView final : public RunObserver {
 public:
  explicit LiveView(const LiveViewOptions& options);
  ~LiveView() override;

  std::string address() const { return server_.address(); }
  void started(System& system, const PinholeCamera& camera, const std::string& dataset) override;
  void frameDone(System& system, size_t frames_done) override;
  void finished(System& system) override;

  size_t published() const { return published_; }  ///< scenes published
  size_t dropped() const { return dropped_; }      ///< snapshots not asked for because one was on its way

 private:
  struct FrameRef {
    int64_t t_ns;
    int ref_kf;
    SE3 T_ref_cam;
  };
  /// With the map quiescent: copies what the page draws.
  /// `tracked`: System::trackedPoints() of the latest frame (its camera frame), taken between frames.
  ViewScene snapshot(const System& system, const std::vector<FrameRef>& frames, const std::vector<Eigen::Vector3f>& tracked,
                     int64_t frames_done, bool finished) const;
  static std::vector<FrameRef> frameRefs(const System& system);
  void encoderLoop();

  LiveViewOptions options_;
  ViewServer server_;
  std::string title_;
  std::chrono::steady_clock::time_point next_;
  std::atomic<bool> in_flight_{false};
  std::atomic<double> cost_s_{0.0};  ///< last snapshot + encoding, seconds
  std::atomic<size_t> published_{0}, dropped_{0};
  std::mutex mutex_;
  std::condition_variable cv_;
  std::optional<ViewScene> pending_;
  bool stop_ = false;
  std::thread encoder_;
};

}  // namespace dsmloop::view
