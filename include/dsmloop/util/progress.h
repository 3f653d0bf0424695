#pragma once
// A one-line progress display (done/total, rate, time left) on stdout, redrawn in place.
// Silent when stdout is not a terminal (logs and pipes stay clean) or when disabled.
#include <chrono>
#include <cstddef>
#include <string>

namespace dsmloop {

class Progress {
 public:
  Progress(std::string label, size_t total, bool enabled = true);
  ~Progress();
  /// Reports that `done` items are finished; redraws at most ~10 times a second.
  void update(size_t done, const std::string& extra = "");
  /// Clears the line.
  void finish();
  bool active() const { return enabled_; }

 private:
  std::string label_;
  size_t total_;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace dsmloop
