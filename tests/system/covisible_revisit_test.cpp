// The covisible part of the LMCW on a rendered revisit (the room, a lap and a third): with
// `covisible_selection: distance` (DSM's distance map) the old keyframes taken into the window BA
// add more of the newest keyframe's view that the temporal window does not see than the ones
// `share` takes (those that see most of the view, much of it seen by the window already).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "dsmloop/synth/synth.h"
#include "dsmloop/system/system.h"
#include "run_system.h"

namespace dsmloop {
namespace {

namespace fs = std::filesystem;

struct Coverage {
  int bas_with_covisible = 0;
  double gain_sum = 0;  // cells of the newest keyframe covered by the covisible keyframes only
  double mean() const { return bas_with_covisible ? gain_sum / bas_with_covisible : 0.0; }
};

// Share of the 16-px cells of the newest keyframe's image that the points of `kfs` fall in.
std::vector<char> cellsCovered(const Keyframe& newest, const std::vector<const Keyframe*>& kfs, const PinholeCamera& cam) {
  const int cw = (cam.width + 15) / 16, ch = (cam.height + 15) / 16;
  std::vector<char> cov(static_cast<size_t>(cw * ch), 0);
  const SE3 T_new_world = newest.T_world_cam.inverse();
  for (const Keyframe* k : kfs) {
    const SE3 T_nk = T_new_world * k->T_world_cam;
    for (const MapPoint& p : k->points) {
      if (p.outlier || p.idepth <= 0) continue;
      const Vec3 X = T_nk * (cam.unproject(Vec2(p.u, p.v)) / p.idepth);
      if (X.z() <= 1e-3) continue;
      const Vec2 uv = cam.project(X);
      if (!cam.inImage(uv, 0)) continue;
      cov[static_cast<size_t>(static_cast<int>(uv.y()) / 16 * cw + static_cast<int>(uv.x()) / 16)] = 1;
    }
  }
  return cov;
}

class CovisibleRevisit : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = (fs::temp_directory_path() / ("dsmloop_covisible_revisit_" + std::to_string(::getpid()))).string();
    fs::remove_all(root_);
    synth::SynthOptions so;
    so.scene.name = "room";
    so.trajectory.name = "circle";
    so.frames = 320;  // one lap (11.8 s) and a third: the start is seen again
    so.seed = 3;
    so.camera.distortion.clear();
    synth::renderDataset(so, root_);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }

  static Coverage run(const std::string& selection) {
    SystemOptions so;
    so.mapping_thread = false;
    so.vocabulary = "none";
    so.covisible_selection = selection;
    Coverage c;
    test::runSystemOver(root_, so, [&](System& system, const PinholeCamera& cam) {
      system.setBundleAdjustmentHook([&c, cam](const std::vector<Keyframe*>& kfs, size_t targets_only) {
        const size_t hosts = kfs.size() - targets_only;
        // The window's keyframes come first (the oldest fixed), then the covisible ones (fixed).
        std::vector<const Keyframe*> temporal, all;
        const Keyframe* newest = nullptr;
        bool any_covisible = false;
        for (size_t i = 0; i < hosts; ++i) {
          const bool covisible = i > 0 && kfs[i]->fixed;
          if (!covisible) temporal.push_back(kfs[i]);
          any_covisible = any_covisible || covisible;
          all.push_back(kfs[i]);
          if (!covisible && (!newest || kfs[i]->id > newest->id)) newest = kfs[i];
        }
        if (!any_covisible || !newest) return;
        const std::vector<char> a = cellsCovered(*newest, all, cam), t = cellsCovered(*newest, temporal, cam);
        int gained = 0;
        for (size_t k = 0; k < a.size(); ++k) gained += a[k] && !t[k];
        ++c.bas_with_covisible;
        c.gain_sum += static_cast<double>(gained) / static_cast<double>(a.size());
      });
    }, test::addFrame, [](System&) {});
    return c;
  }
  static inline std::string root_;
};

TEST_F(CovisibleRevisit, DistanceSelectionAddsMoreOfTheViewTheWindowDoesNotSee) {
  const Coverage share = run("share"), distance = run("distance");
  std::printf("window BAs with covisible keyframes: share %d, distance %d; mean share of the newest keyframe's cells "
              "added by them: share %.4f, distance %.4f\n",
              share.bas_with_covisible, distance.bas_with_covisible, share.mean(), distance.mean());
  ASSERT_GT(share.bas_with_covisible, 20);
  ASSERT_GT(distance.bas_with_covisible, 20);
  // Measured: 0.0415 against 0.0282 of the cells (a third more of the empty view filled): at least
  // a fifth more is asked.
  EXPECT_GT(distance.mean(), 1.2 * share.mean());
}

}  // namespace
}  // namespace dsmloop
