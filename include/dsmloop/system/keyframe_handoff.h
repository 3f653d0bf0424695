#pragma once
// KeyframeHandoff: the state the tracking side (FrameTracker, caller's thread) and the mapping
// side (WindowMapper, mapping thread) share, in one place: the Map, the one-slot keyframe job
// inbox, the reference the mapper publishes for tracking, the mapper-busy flag, and the
// functions waiting to run while the mapper is idle. Everything but the Map is guarded by one
// mutex, taken only in this class's methods (the Map has its own, Map::mutex()).
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "dsmloop/frontend/tracker.h"
#include "dsmloop/geometry/se3.h"
#include "dsmloop/image/pyramid.h"
#include "dsmloop/mapping/map.h"
#include "dsmloop/util/timer.h"

namespace dsmloop {

/// A frame the tracking side made a keyframe: everything the mapper needs to map it.
struct KeyframeJob {
  ImagePyramid pyr;
  cv::Mat image;
  size_t index = 0;
  int64_t t_ns = 0;
  double exposure = 1.0;
  SE3 T_world_cam;
  AffineLight light;
  size_t frame_record = 0;  ///< index into the tracker's frame records of the keyframe's own frame
  int segment = 0;          ///< map segment the keyframe belongs to (the tracker's, when made)
};

/// The mapper's answer to a keyframe job: the new tracking reference.
struct ReferenceUpdate {
  std::unique_ptr<Tracker> tracker;
  Keyframe* kf = nullptr;
  size_t frame_record = 0;
  /// The window's poses when it was published: the tracking thread may adopt it while the
  /// mapper is already optimising the next keyframe's window (and writing those poses).
  std::vector<std::pair<const Keyframe*, SE3>> poses;
};

class KeyframeHandoff {
 public:
  /// `mapping_thread`: whether a mapping thread drains the inbox (false: the caller maps inline,
  /// the busy flag is never set and waitIdle() never blocks).
  explicit KeyframeHandoff(bool mapping_thread) : mapping_thread_(mapping_thread) {}

  /// The map. Keyframes, poses and points are written by the mapping side (in the caller's
  /// thread only while the mapper is idle: initialisation, a tracking loss); the tracking side
  /// reads its reference keyframe through a pointer.
  Map& map() { return map_; }
  const Map& map() const { return map_; }

  // --- tracking side (caller's thread) ---
  /// Whether the mapper is on a job or has published a reference not adopted yet.
  bool busyOrPublished();
  /// Blocks until the mapper has no job and no idle function running or queued.
  void waitIdle();
  /// Whether a keyframe job may be handed over now: true at once when the mapper is idle; when
  /// it is busy, false at once if `may_defer`, else true after waiting for it (the wait is timed
  /// as "wait_mapper").
  bool readyForJob(bool may_defer, StageTimings& timings);
  /// Hands a job to the mapping thread (after readyForJob): the mapper is busy from now on.
  void submit(KeyframeJob job);
  /// The newest published reference, taken out of the hand-off (nullopt: none since the last).
  std::optional<ReferenceUpdate> takePublished();
  /// Drops a published reference nobody is to adopt (the tracking of its segment was lost).
  void dropPublished();

  // --- mapping side ---
  /// Publishes the reference made from the newest keyframe (replacing one not adopted yet).
  void publish(ReferenceUpdate up);
  /// What the mapping thread does next: the queued idle functions (run first, with the mapper
  /// marked busy), else the keyframe job.
  struct Work {
    std::optional<KeyframeJob> job;
    std::vector<std::function<void()>> idle_functions;
  };
  /// Mapping thread: blocks until there is work; nullopt when stop() was called and nothing is
  /// left to do.
  std::optional<Work> nextWork();
  /// Mapping thread: the work from nextWork() is done (the mapper is idle unless a job waits).
  void workDone();
  /// Asks the mapping thread to end once the inbox is empty.
  void stop();

  // --- any thread ---
  /// Queues `fn` to run in the mapping thread between two jobs (the map quiescent). In
  /// deterministic mode the System drains the queue itself (takeIdleFunctions).
  void runWhenIdle(std::function<void()> fn);
  /// The queued idle functions, taken out (deterministic mode: the caller runs them).
  std::vector<std::function<void()>> takeIdleFunctions();

 private:
  const bool mapping_thread_;
  Map map_;
  std::mutex mutex_;  ///< guards everything below
  std::condition_variable cv_;
  std::optional<KeyframeJob> job_;  ///< one job at a time: the tracker only submits when the mapper is idle
  bool busy_ = false;               ///< a job (or idle functions) submitted and not finished
  bool stop_ = false;
  std::optional<ReferenceUpdate> published_;
  std::vector<std::function<void()>> idle_functions_;
};

}  // namespace dsmloop
