#include "dsmloop/system/system.h"

#include <opencv2/core.hpp>

namespace dsmloop {

System::System(const PinholeCamera& camera, const SystemOptions& options) : options_(options), handoff_(options.mapping_thread) {
  options_.check();
  cv::setRNGSeed(options_.seed);
  mapper_ = std::make_unique<WindowMapper>(camera, options_, handoff_, stats_, timings_);
  tracker_ = std::make_unique<FrameTracker>(camera, options_, handoff_, *mapper_, stats_, timings_);
  if (options_.mapping_thread) mapping_thread_ = std::thread([this] { mappingLoop(); });
}

System::~System() {
  handoff_.stop();
  if (mapping_thread_.joinable()) mapping_thread_.join();
}

void System::mappingLoop() {
  while (std::optional<KeyframeHandoff::Work> work = handoff_.nextWork()) {
    for (const std::function<void()>& fn : work->idle_functions) fn();
    if (work->job) mapper_->mapKeyframe(std::move(*work->job));
    handoff_.workDone();
  }
}

void System::addFrame(size_t index, int64_t t_ns, const cv::Mat& image, double exposure_ms) {
  struct InAddFrame {
    bool& flag;
    explicit InAddFrame(bool& f) : flag(f) { flag = true; }
    ~InAddFrame() { flag = false; }
  };
  {
    const InAddFrame in(in_add_frame_);
    std::optional<KeyframeJob> job = tracker_->addFrame(index, t_ns, image, exposure_ms);
    if (job) {
      if (!options_.mapping_thread) {
        mapper_->mapKeyframe(std::move(*job));
        tracker_->adoptReference();
      } else {
        handoff_.submit(std::move(*job));
      }
    }
  }
  if (!options_.mapping_thread) runQueuedInline();
}

void System::skipFrame(size_t index, int64_t t_ns) { tracker_->skipFrame(index, t_ns); }

void System::finish() {
  handoff_.waitIdle();
  tracker_->adoptReference();
}

void System::runWhenMapperIdle(std::function<void()> fn) {
  if (options_.mapping_thread || in_add_frame_)
    handoff_.runWhenIdle(std::move(fn));
  else
    fn();
}

void System::runQueuedInline() {
  // A function may queue more (from a hook it triggers): run until none is left.
  for (std::vector<std::function<void()>> fns = handoff_.takeIdleFunctions(); !fns.empty(); fns = handoff_.takeIdleFunctions())
    for (const std::function<void()>& fn : fns) fn();
}

std::optional<SE3> System::framePose(const FrameRecord& f) const {
  if (!f.tracked || f.ref_kf < 0) return std::nullopt;
  return handoff_.map().keyframe(static_cast<size_t>(f.ref_kf)).T_world_cam * f.T_ref_cam;
}

}  // namespace dsmloop
