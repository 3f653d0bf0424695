// The hand-off between the tracking and the mapping side, and the two hooks for a loop closer:
// functions run with the mapper idle (exactly once, between two keyframe jobs) and the keyframe
// final hook (once per keyframe leaving the window).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <set>
#include <thread>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/frame_stream.h"
#include "dsmloop/synth/synth.h"
#include "dsmloop/system/keyframe_handoff.h"
#include "dsmloop/system/system.h"
#include "run_system.h"

namespace dsmloop {
namespace {

TEST(KeyframeHandoff, IdleFunctionsRunBeforeTheWaitingJobAndKeepTheMapperBusy) {
  KeyframeHandoff h(true);
  StageTimings timings;
  EXPECT_TRUE(h.readyForJob(true, timings));
  KeyframeJob job;
  job.index = 7;
  h.submit(std::move(job));
  int runs = 0;
  h.runWhenIdle([&] { ++runs; });
  EXPECT_FALSE(h.readyForJob(true, timings));  // busy with the job: a deferrable keyframe waits
  auto w1 = h.nextWork();
  ASSERT_TRUE(w1);
  EXPECT_FALSE(w1->job);
  ASSERT_EQ(w1->idle_functions.size(), 1u);
  for (auto& fn : w1->idle_functions) fn();
  h.workDone();
  EXPECT_TRUE(h.busyOrPublished());  // the job still waits
  auto w2 = h.nextWork();
  ASSERT_TRUE(w2 && w2->job);
  EXPECT_EQ(w2->job->index, 7u);
  EXPECT_TRUE(w2->idle_functions.empty());
  h.workDone();
  EXPECT_FALSE(h.busyOrPublished());
  EXPECT_EQ(runs, 1);
  h.stop();
  EXPECT_FALSE(h.nextWork());
}

TEST(KeyframeHandoff, WaitIdleWaitsForQueuedIdleFunctions) {
  KeyframeHandoff h(true);
  std::atomic<int> runs{0};
  std::thread mapper([&] {
    while (auto w = h.nextWork()) {
      for (auto& fn : w->idle_functions) fn();
      h.workDone();
    }
  });
  h.runWhenIdle([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    ++runs;
  });
  h.waitIdle();
  EXPECT_EQ(runs.load(), 1);
  h.stop();
  mapper.join();
  EXPECT_EQ(runs.load(), 1);
}

class SystemHooks : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    synth::SynthOptions so;
    so.scene.name = "room";
    so.trajectory.name = "circle";
    so.frames = 70;
    so.seed = 3;
    dataset_ = new std::string((std::filesystem::temp_directory_path() / ("dsmloop_hooks_" + std::to_string(::getpid()))).string());
    std::filesystem::remove_all(*dataset_);
    synth::renderDataset(so, *dataset_);
  }
  static void TearDownTestSuite() {
    std::filesystem::remove_all(*dataset_);
    delete dataset_;
  }
  static std::string* dataset_;

  /// Runs the System over the sequence; `before_frame(system, i)` is called before each frame.
  static void run(bool mapping_thread, const std::function<void(System&)>& setup,
                  const std::function<void(System&, size_t)>& before_frame) {
    SystemOptions so;
    so.mapping_thread = mapping_thread;
    so.vocabulary = "none";
    size_t i = 0;
    test::runSystemOver(
        *dataset_, so, [&](System& system, const PinholeCamera&) { setup(system); },
        [&](System& system, const StreamFrame& f) {
          before_frame(system, i++);
          test::addFrame(system, f);
        },
        [](System& system) { check_(system); });
  }
  static inline std::function<void(const System&)> check_;
};
std::string* SystemHooks::dataset_ = nullptr;

TEST_F(SystemHooks, DeterministicIdleFunctionRunsOnceBetweenJobsInline) {
  int frame = -1;          // the frame being added (-1: between addFrame calls)
  int in_job = 0;          // inside a hook called by a keyframe job
  int queued_in = -1, ran_in = -1, runs = 0, outside_runs = 0;
  std::set<int> finals;
  bool repeated = false, unfixed = false, ran_in_job = false;
  System* sys = nullptr;
  check_ = [&](const System& s) {
    EXPECT_FALSE(finals.empty());
    EXPECT_FALSE(repeated);
    EXPECT_FALSE(unfixed);
    for (int id : finals) EXPECT_LT(static_cast<size_t>(id), s.map().size());
  };
  run(false, [&](System& s) {
    sys = &s;
    s.setKeyframeFinalHook([&](Keyframe& k) {
      ++in_job;
      repeated |= !finals.insert(k.id).second;
      unfixed |= !k.fixed;
      if (queued_in < 0) {
        queued_in = frame;
        sys->runWhenMapperIdle([&] {
          ++runs;
          ran_in = frame;
          ran_in_job |= in_job > 0;
        });
        EXPECT_EQ(runs, 0);  // not inside the job
      }
      --in_job;
    });
  }, [&](System& s, size_t i) {
    frame = static_cast<int>(i);
    if (i == 5) {
      s.runWhenMapperIdle([&] { ++outside_runs; });  // between frames: at once
      EXPECT_EQ(outside_runs, 1);
    }
  });
  EXPECT_EQ(outside_runs, 1);
  ASSERT_GE(queued_in, 0);
  EXPECT_EQ(runs, 1);
  EXPECT_EQ(ran_in, queued_in);  // right after that frame's mapping work
  EXPECT_FALSE(ran_in_job);
}

TEST_F(SystemHooks, ThreadedIdleFunctionRunsOnceInTheMappingThreadBetweenJobs) {
  std::atomic<int> ba_calls{0}, runs{0};
  std::atomic<bool> overlapped{false}, wrong_thread{false};
  std::set<int> finals;
  bool repeated = false;
  const std::thread::id caller = std::this_thread::get_id();
  std::thread::id mapping_thread;
  check_ = [&](const System&) {};
  auto idle = [&] {
    const int before = ba_calls.load();
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    overlapped = overlapped || ba_calls.load() != before;  // no window BA while it runs
    wrong_thread = wrong_thread || std::this_thread::get_id() == caller;
    ++runs;
  };
  run(true, [&](System& s) {
    s.setBundleAdjustmentHook([&](const std::vector<Keyframe*>&, size_t) { ++ba_calls; });
    s.setKeyframeFinalHook([&](Keyframe& k) {
      mapping_thread = std::this_thread::get_id();
      repeated |= !finals.insert(k.id).second;
    });
  }, [&](System& s, size_t i) {
    if (i == 20 || i == 69) s.runWhenMapperIdle(idle);  // the last one just before finish()
  });
  EXPECT_EQ(runs.load(), 2);  // finish() waited for the second
  EXPECT_FALSE(overlapped.load());
  EXPECT_FALSE(wrong_thread.load());
  EXPECT_FALSE(repeated);
  EXPECT_FALSE(finals.empty());
  EXPECT_NE(mapping_thread, caller);
}

}  // namespace
}  // namespace dsmloop
