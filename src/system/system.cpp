#include "dsmloop/system/system.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>
#include <thread>

#include <opencv2/core.hpp>

#include "dsmloop/mapping/corner_depths.h"
#include "dsmloop/util/error.h"

namespace dsmloop {

System::System(const PinholeCamera& camera, const SystemOptions& options) : options_(options), handoff_(options.mapping_thread) {
  options_.check();
  cv::setRNGSeed(options_.seed);
  mapper_ = std::make_unique<WindowMapper>(camera, options_, handoff_, stats_, timings_);
  tracker_ = std::make_unique<FrameTracker>(camera, options_, handoff_, *mapper_, stats_, timings_);
  mapper_->setKeyframeFinalHook([this](Keyframe& kf) {
    if (loop_) {
      const std::vector<double> depths = cornerDepths(kf, mapper_->localMapOf(kf), mapper_->camera(), options_.loop.corner_depth_radius_px);
      loop_->addKeyframe(kf, mapper_->camera(), &depths);
    }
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
  const size_t loaded = static_cast<size_t>(localisation_.map_keyframes);
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    for (size_t i = 0; i < map.size(); ++i) {
      Keyframe& k = map.keyframe(i);
      if (i < loaded) k.segment = corr->mergedSegment(k.segment);  // a loaded keyframe is never moved
      else scale[i] = applyCorrection(*corr, k);
    }
    if (loaded > 0) {
      map_segments_.clear();
      for (size_t i = 0; i < loaded; ++i) map_segments_.push_back(map.keyframe(i).segment);
      std::sort(map_segments_.begin(), map_segments_.end());
      map_segments_.erase(std::unique(map_segments_.begin(), map_segments_.end()), map_segments_.end());
    }
  }
  tracker_->applyCorrection(*corr, scale);
  if (loaded > 0 && !localisation_.first_frames &&
      std::binary_search(map_segments_.begin(), map_segments_.end(), tracker_->segment()) && !tracker_->frames().empty()) {
    localisation_.first_frames = tracker_->frames().size();
    localisation_.first_frame_index = tracker_->frames().back().index;
    if (first_frame_time_)
      localisation_.first_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - *first_frame_time_).count();
  }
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
  if (!first_frame_time_) first_frame_time_ = std::chrono::steady_clock::now();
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
  if (loop_) {
    // Every queued keyframe verified and every correction applied, then the last optimisation.
    for (;;) {
      applyLoopCorrection();
      loop_->waitIdle();
      if (!loop_->pendingCorrection()) break;
    }
    if (loop_->finalOptimisation()) applyLoopCorrection();
  }
  tracker_->finish();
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

void System::loadMap(MapFile file, bool localise_only, const std::string& source) {
  Map& map = handoff_.map();
  if (map.size() > 0 || !tracker_->frames().empty()) throw std::logic_error("System::loadMap: the system has a map already");
  if (!vocabulary_) throw InputError(source, "a map can only be used with place recognition (no vocabulary: pass --vocab FILE)");
  if (!loop_) throw InputError(source, "a map can only be used with loop closure on (--loop on): the session is placed in it by a loop");
  if (file.database.empty())
    throw InputError(source, "the map has no place database (it was saved without a vocabulary): a session cannot be placed in it");
  const PinholeCamera cam = mapper_->camera();
  if (file.camera.width != cam.width || file.camera.height != cam.height)
    throw InputError(source, "the map's camera is " + std::to_string(file.camera.width) + "x" + std::to_string(file.camera.height) +
                                 ", the dataset's " + std::to_string(cam.width) + "x" + std::to_string(cam.height));
  loadMapDatabase(file, *vocabulary_, mapper_->database(), source);
  const int n = static_cast<int>(file.keyframes.size());
  int next_segment = 0;
  {
    std::lock_guard<std::mutex> lock(map.mutex());
    for (std::unique_ptr<Keyframe>& k : file.keyframes) {
      next_segment = std::max(next_segment, k->segment + 1);
      map_segments_.push_back(k->segment);
      map.addKeyframe(std::move(k));
    }
  }
  std::sort(map_segments_.begin(), map_segments_.end());
  map_segments_.erase(std::unique(map_segments_.begin(), map_segments_.end()), map_segments_.end());
  mapper_->adoptLoadedMap(n, localise_only);
  tracker_->startSegmentsAt(next_segment);
  for (int i = 0; i < n; ++i) {
    const Keyframe& k = map.keyframe(static_cast<size_t>(i));
    const std::vector<double> depths = cornerDepths(k, mapper_->localMapOf(k), cam, options_.loop.corner_depth_radius_px);
    loop_->addMapKeyframe(k, cam, &depths);
  }
  loaded_loops_ = file.loops;
  localisation_ = {};
  localisation_.map_keyframes = n;
  localisation_.localise_only = localise_only;
}

bool System::inMapFrame(const Keyframe& kf) const {
  return localisation_.map_keyframes == 0 || std::binary_search(map_segments_.begin(), map_segments_.end(), kf.segment);
}

std::vector<std::pair<int, int>> System::acceptedLoops() const {
  std::vector<std::pair<int, int>> out = loaded_loops_;
  if (loop_)
    for (const auto& e : loop_->acceptedLoops()) out.push_back(e);
  return out;
}

std::optional<SE3> System::framePose(const FrameRecord& f) const {
  if (!f.tracked || f.ref_kf < 0) return std::nullopt;
  return handoff_.map().keyframe(static_cast<size_t>(f.ref_kf)).T_world_cam * f.T_ref_cam;
}

}  // namespace dsmloop
