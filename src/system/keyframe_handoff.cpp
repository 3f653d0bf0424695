#include "dsmloop/system/keyframe_handoff.h"

namespace dsmloop {

bool KeyframeHandoff::busyOrPublished() {
  std::lock_guard<std::mutex> lock(mutex_);
  return busy_ || published_.has_value();
}

void KeyframeHandoff::waitIdle() {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [this] { return !busy_ && (!mapping_thread_ || idle_functions_.empty()); });
}

bool KeyframeHandoff::readyForJob(bool may_defer, StageTimings& timings) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (busy_) {
    if (may_defer) return false;
    Timer tw;
    cv_.wait(lock, [this] { return !busy_; });
    timings.add("wait_mapper", tw.elapsedMs());
  }
  return true;
}

void KeyframeHandoff::submit(KeyframeJob job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    busy_ = true;
    job_ = std::move(job);
  }
  cv_.notify_all();
}

std::optional<ReferenceUpdate> KeyframeHandoff::takePublished() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!published_) return std::nullopt;
  std::optional<ReferenceUpdate> up = std::move(published_);
  published_.reset();
  return up;
}

void KeyframeHandoff::dropPublished() {
  std::lock_guard<std::mutex> lock(mutex_);
  published_.reset();
}

void KeyframeHandoff::publish(ReferenceUpdate up) {
  std::lock_guard<std::mutex> lock(mutex_);
  published_ = std::move(up);
}

std::optional<KeyframeHandoff::Work> KeyframeHandoff::nextWork() {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait(lock, [this] { return stop_ || job_.has_value() || !idle_functions_.empty(); });
  Work w;
  if (!idle_functions_.empty()) {
    w.idle_functions.swap(idle_functions_);
    busy_ = true;
  } else if (job_) {
    w.job = std::move(*job_);
    job_.reset();
  } else {
    return std::nullopt;  // stopped, nothing left
  }
  return w;
}

void KeyframeHandoff::workDone() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // A job cannot arrive during a job (the tracker submits only to an idle mapper), but may
    // wait in the slot while idle functions ran before it.
    busy_ = job_.has_value();
  }
  cv_.notify_all();
}

void KeyframeHandoff::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
}

void KeyframeHandoff::runWhenIdle(std::function<void()> fn) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    idle_functions_.push_back(std::move(fn));
  }
  cv_.notify_all();
}

std::vector<std::function<void()>> KeyframeHandoff::takeIdleFunctions() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::function<void()>> out;
  out.swap(idle_functions_);
  return out;
}

}  // namespace dsmloop
