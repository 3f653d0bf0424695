#include "dsmloop/util/progress.h"

#include <unistd.h>

#include <cstdio>

namespace dsmloop {

Progress::Progress(std::string label, size_t total, bool enabled)
    : label_(std::move(label)), total_(total), enabled_(enabled && isatty(STDOUT_FILENO) == 1) {
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

Progress::~Progress() { finish(); }

void Progress::update(size_t done, const std::string& extra) {
  if (!enabled_ || finished_) return;
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  const double left = rate > 0 && total_ > done ? static_cast<double>(total_ - done) / rate : 0.0;
  std::printf("\r%s %zu/%zu  %.1f/s  %.0f s left  %s\033[K", label_.c_str(), done, total_, rate, left,
              extra.c_str());
  std::fflush(stdout);
}

void Progress::finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  std::printf("\r\033[K");
  std::fflush(stdout);
}

}  // namespace dsmloop
