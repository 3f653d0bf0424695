// The viewer's page in a real browser: Debian's chromium, headless, with WebGL in software
// (SwiftShader). The page's own state (window.dsmloopViewer.state, mirrored into
// <pre id="dsmloop-state">) must hold the scene's numbers, and a screenshot must show the map.
// Skipped, with the reason, when chromium is not installed (scripts/install_deps.sh installs it).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "dsmloop/util/atomic_file.h"
#include "dsmloop/view/page.h"
#include "dsmloop/view/scene.h"
#include "dsmloop/view/server.h"
#include "browser.h"
#include "view_fixture.h"

namespace {
namespace fs = std::filesystem;
using namespace dsmloop;
using namespace dsmloop::view;
using dsmloop::testing::FakeRun;
using dsmloop::testing::chromiumPath;
using dsmloop::testing::pageState;
using dsmloop::testing::runChromium;

class Browser : public ::testing::Test {
 protected:
  void SetUp() override {
    if (chromiumPath().empty()) GTEST_SKIP() << "chromium is not installed (apt-get install chromium; or set DSMLOOP_CHROMIUM)";
    profile_ = fs::temp_directory_path() / ("dsmloop_chromium_" + std::to_string(::getpid()));
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(profile_, ec);
  }
  void expectScene(const nlohmann::json& st, const FakeRun& run) {
    ASSERT_TRUE(st.is_object()) << "no page state in the DOM";
    EXPECT_EQ(st["error"], nullptr) << st.dump();
    EXPECT_TRUE(st["ready"].get<bool>()) << st.dump();
    EXPECT_TRUE(st["webgl"].get<bool>()) << st.dump();
    EXPECT_GE(st["frames_rendered"].get<int>(), 1);
    EXPECT_EQ(st["points"], run.points);
    EXPECT_EQ(st["keyframes"], run.keyframes);
    EXPECT_EQ(st["window"], 4);
    EXPECT_EQ(st["loops"], 2);
    EXPECT_EQ(st["trajectory"], run.frames);
  }
  fs::path profile_;
};

TEST_F(Browser, FinishedRunPageHoldsTheScene) {
  FakeRun run("browser_page");
  const nlohmann::json j = sceneToJson(loadViewScene(run.dir.string()));
  const fs::path html = run.dir / "view.html";
  writeFileAtomic(html.string(), viewerPage(&j));
  expectScene(pageState(runChromium("file://" + html.string(), "--dump-dom", profile_)), run);
}

TEST_F(Browser, ScreenshotShowsTheMap) {
  FakeRun run("browser_shot");
  const nlohmann::json j = sceneToJson(loadViewScene(run.dir.string()));
  const fs::path html = run.dir / "view.html", png = run.dir / "view.png";
  writeFileAtomic(html.string(), viewerPage(&j));
  runChromium("file://" + html.string(), "--window-size=800,600 --screenshot='" + png.string() + "'", profile_);
  const cv::Mat img = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(img.empty()) << "no screenshot";
  EXPECT_EQ(img.cols, 800);
  // Pixels by what they show: the background (#1b1d22), the keyframes' blue (#4da3ff) and the
  // window's orange (#ff9a2e), with some slack for antialiasing.
  size_t background = 0, blue = 0, orange = 0;
  for (int y = 0; y < img.rows; ++y)
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);  // BGR
      const int b = p[0], g = p[1], r = p[2];
      if (std::abs(b - 0x22) < 6 && std::abs(g - 0x1d) < 6 && std::abs(r - 0x1b) < 6) ++background;
      if (b > 200 && g > 120 && g < 200 && r < 120) ++blue;
      if (r > 200 && g > 120 && g < 190 && b < 90) ++orange;
    }
  const size_t all = static_cast<size_t>(img.total());
  EXPECT_GT(background, all / 2) << "the page is not the viewer";
  EXPECT_LT(background, all - all / 50) << "nothing drawn";
  EXPECT_GT(blue, 30u) << "no keyframes drawn";
  EXPECT_GT(orange, 10u) << "no window drawn";
}

TEST_F(Browser, ServedPageFetchesTheScene) {
  FakeRun run("browser_served");
  ServerOptions o;
  o.port = 0;
  ViewServer server(o);
  server.publish(sceneToJson(loadViewScene(run.dir.string())));
  expectScene(pageState(runChromium(server.address(), "--dump-dom", profile_)), run);
}

}  // namespace
