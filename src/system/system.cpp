#include "dsmloop/system/system.h"

#include <chrono>
#include <thread>

#include <opencv2/core.hpp>

namespace dsmloop {

System::System(const PinholeCamera& camera, const SystemOptions& options) : options_(options), handoff_(options.mapping_thread) {
  options_.check();
  cv::setRNGSeed(options_.seed);
  mapper_ = std::make_unique<WindowMapper>(camera, options_, handoff_, stats_, timings_);
  tracker_ = std::make_unique<FrameTracker>(camera, options_, handoff_, *mapper_, stats_, timings_);
  mapper_->setKeyframeFinalHook([this](Keyframe& kf) {
    if (loop_) loop_->addKeyframe(kf, mapper_->camera());
    if (user_final_hook_) user_final_hook_(kf);
  });
  if (options_.mapping_thread) mapping_thread_ = std::thread([this] { mappingLoop(); });
}

void System::setVocabulary(const Vocabulary* vocabulary) {
  vocabulary_ = vocabulary;
  mapper_->setVocabulary(vocabulary);
  loop_.reset();
  if (vocabulary && options_.loop.enabled)
    loop_ = std::make_unique<LoopCloser>(options_.loop, *vocabulary, mapper_->database(), options_.mapping_thread,
                                         static_cast<uint64_t>(options_.seed));
  mapper_->setReuseGate(loop_ ? options_.loop.reuse_recent : -1);
}

void System::applyLoopCorrection() {
  if (!loop_) return;
  const std::optional<MapCorrection> corr = loop_->pendingCorrection();
  if (!corr) return;
  Timer t;
  handoff_.waitIdle();
  tracker_->adoptReference();
  Map& map = handoff_.map();
  std::vector<double> scale(map.size(), 1.0);
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    for (size_t i = 0; i < map.size(); ++i) scale[i] = applyCorrection(*corr, map.keyframe(i));
  }
  tracker_->applyCorrection(*corr, scale);
  if (map.size() > 0) mapper_->reusableUpTo(map.back().id);
  loop_->correctionApplied(corr->generation);
  timings_.add("loop_correction", t.elapsedMs());
}

System::~System() {
  handoff_.stop();
  if (mapping_thread_.joinable()) mapping_thread_.join();
}

void System::mappingLoop() {
  while (std::optional<KeyframeHandoff::Work> work = handoff_.nextWork()) {
    for (const std::function<void()>& fn : work->idle_functions) fn();
    if (work->job && options_.mapper_delay_ms > 0)
      std::this_thread::sleep_for(std::chrono::microseconds(static_cast<int64_t>(options_.mapper_delay_ms * 1000)));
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
  applyLoopCorrection();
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
  if (!loop_) return;
  // Every queued keyframe verified and every correction applied, then the last optimisation.
  for (;;) {
    applyLoopCorrection();
    loop_->waitIdle();
    if (!loop_->pendingCorrection()) break;
  }
  if (loop_->finalOptimisation()) applyLoopCorrection();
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
