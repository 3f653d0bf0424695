#pragma once
// Wall-clock timing and per-stage statistics (mean and max milliseconds).
#include <chrono>
#include <map>
#include <mutex>
#include <string>

namespace dsmloop {

class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  double elapsedMs() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
  }
  void reset() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

struct StageStat {
  double total_ms = 0, max_ms = 0;
  size_t count = 0;
  double meanMs() const { return count ? total_ms / static_cast<double>(count) : 0.0; }
};

/// Thread-safe collection of stage timings.
class StageTimings {
 public:
  void add(const std::string& stage, double ms) {
    std::lock_guard<std::mutex> lock(mutex_);
    StageStat& s = stats_[stage];
    s.total_ms += ms;
    s.max_ms = ms > s.max_ms ? ms : s.max_ms;
    ++s.count;
  }
  std::map<std::string, StageStat> snapshot() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
  }

 private:
  mutable std::mutex mutex_;
  std::map<std::string, StageStat> stats_;
};

/// Peak resident memory of this process in MiB (from /proc/self/status VmHWM).
double peakMemoryMiB();
/// Resident memory of this process now, in MiB (VmRSS).
double currentMemoryMiB();

}  // namespace dsmloop
