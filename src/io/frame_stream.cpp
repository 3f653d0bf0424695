#include "dsmloop/io/frame_stream.h"

#include <spdlog/spdlog.h>

#include "dsmloop/io/photometric.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/options.h"

namespace dsmloop {

void FrameStreamOptions::check() const {
  requireOption(queue_capacity >= 1 && queue_capacity <= 1024, "stream.queue_capacity", "must be in [1, 1024]");
  requireOption(blank_max_range >= -1 && blank_max_range <= 255, "stream.blank_max_range", "must be in [-1, 255]");
  undistort.check();
}

namespace {
UndistortOptions chooseUndistort(const Dataset& ds, const FrameStreamOptions& o) {
  const bool user_set = o.undistort.out_width != 0 || o.undistort.alpha != 0;
  return user_set ? o.undistort : ds.undistortOptions();
}
}  // namespace

FrameStream::FrameStream(const Dataset& dataset, const FrameStreamOptions& options)
    : dataset_(dataset),
      options_((options.check(), options)),
      undistorter_(dataset.calibration(), chooseUndistort(dataset, options)) {
  use_photometric_ = options_.photometric && !dataset_.photometric().empty();
  thread_ = std::thread([this] { produce(); });
}

FrameStream::~FrameStream() { stop(); }

void FrameStream::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

StreamFrame FrameStream::prepare(size_t i) const {
  StreamFrame f;
  f.index = i;
  f.t_ns = dataset_.timestampNs(i);
  f.name = dataset_.frameName(i);
  f.exposure_ms = dataset_.exposureMs(i);
  cv::Mat raw;
  try {
    raw = dataset_.loadImage(i);
  } catch (const InputError& e) {
    f.corrupt = true;
    f.error = e.what();
    return f;
  } catch (const cv::Exception& e) {
    f.corrupt = true;
    f.error = f.name + ": cannot decode image (" + e.err + ")";
    return f;
  }
  if (options_.blank_max_range >= 0) {
    double lo = 0, hi = 0;
    cv::minMaxLoc(raw, &lo, &hi);
    if (hi - lo <= options_.blank_max_range) {
      f.corrupt = true;
      f.error = f.name + (lo == hi ? ": blank image (every pixel is " + std::to_string(static_cast<int>(lo)) + ")"
                                   : ": blank image (every pixel within " + std::to_string(static_cast<int>(lo)) + "-" +
                                         std::to_string(static_cast<int>(hi)) + ")");
      return f;
    }
  }
  if (use_photometric_) {
    // On the 1/4 grey-level grid: what the keyframes keep compressed is then exact.
    f.image = quantiseIrradiance(undistorter_.undistort(applyPhotometric(dataset_.photometric(), raw)));
  } else if (options_.to_float) {
    cv::Mat fl;
    raw.convertTo(fl, CV_32F);
    f.image = undistorter_.undistort(fl);
  } else {
    f.image = undistorter_.undistort(raw);
  }
  return f;
}

void FrameStream::produce() {
  try {
    for (size_t i = 0; i < dataset_.size(); ++i) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [&] { return stop_ || queue_.size() < static_cast<size_t>(options_.queue_capacity); });
        if (stop_) break;
      }
      StreamFrame f = prepare(i);  // outside the lock: decoding overlaps with the consumer
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stop_) break;
        queue_.push_back(std::move(f));
        max_queued_ = std::max(max_queued_, queue_.size());
      }
      cv_.notify_all();
    }
  } catch (...) {
    std::lock_guard<std::mutex> lock(mutex_);
    error_ = std::current_exception();
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = true;
  }
  cv_.notify_all();
}

std::optional<StreamFrame> FrameStream::next() {
  while (true) {
    StreamFrame f;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || !queue_.empty() || done_; });
      if (queue_.empty()) {
        if (error_) {
          auto e = error_;
          error_ = nullptr;
          std::rethrow_exception(e);
        }
        return std::nullopt;
      }
      f = std::move(queue_.front());
      queue_.pop_front();
      if (f.corrupt) skipped_.push_back({f.index, f.name, f.error});
    }
    cv_.notify_all();
    if (!f.corrupt) return f;
    spdlog::warn("{} frame {} ({}): {}", options_.return_corrupt ? "corrupt" : "skipping corrupt", f.index, f.name, f.error);
    if (options_.return_corrupt) return f;
  }
}

size_t FrameStream::skippedCount() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return skipped_.size();
}

std::vector<SkippedFrame> FrameStream::skipped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return skipped_;
}

size_t FrameStream::maxQueued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return max_queued_;
}

}  // namespace dsmloop
