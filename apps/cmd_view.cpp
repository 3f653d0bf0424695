// dsmloop view OUT_DIR | MAP_FILE: the map of a finished run (or a saved map) in a browser (docs/view.md). Serves the page on
// localhost and prints its address (Ctrl-C ends it), or with --html FILE writes one self-contained
// HTML file and exits.
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>

#include "commands.h"
#include "dsmloop/util/atomic_file.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/interrupt.h"
#include "dsmloop/view/page.h"
#include "dsmloop/view/scene.h"
#include "dsmloop/view/server.h"

namespace dsmloop::app {
namespace {

struct ViewArgs {
  std::string out_dir;
  std::string html;
  view::ViewLoadOptions load;
  view::ServerOptions server;
};

int runView(const ViewArgs& a) {
  const view::ViewScene scene = view::loadSceneFrom(a.out_dir, a.load);
  const nlohmann::json j = view::sceneToJson(scene);
  std::fprintf(stderr, "view: %zu points, %zu keyframes (%zu in the window), %zu loop edges, %zu poses; %s\n",
               scene.points.size(), scene.keyframes.size(), scene.window.size(), scene.loops.size(),
               scene.trajectory.size(), scene.ground_truth_note.c_str());
  if (!a.html.empty()) {
    const std::string page = view::viewerPage(&j, a.server.page);
    writeFileAtomic(a.html, page);
    std::printf("%s\n", a.html.c_str());
    return 0;
  }
  view::ViewServer server(a.server);
  server.publish(j);
  InterruptScope interrupt;
  std::printf("%s\n", server.address().c_str());
  std::fflush(stdout);
  std::fprintf(stderr, "view: serving on %s (Ctrl-C to stop)\n", server.address().c_str());
  while (!interruptSignal()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  server.stop();
  return 0;
}

const bool registered = registerCommand("view", [](CLI::App& root, int& exit_code) {
  auto a = std::make_shared<ViewArgs>();
  CLI::App* cmd = root.add_subcommand("view", "Show a run's map, keyframes, trajectory and loops in a browser");
  cmd->add_option("OUT_DIR", a->out_dir, "output folder of dsmloop run, or a map file of --save-map")->required();
  cmd->add_option("--html", a->html, "write one self-contained HTML file instead of serving");
  cmd->add_option("--port", a->server.port, "port on localhost (0: any free one)")->capture_default_str()->check(CLI::Range(0, 65535));
  cmd->add_option("--host", a->server.host, "address to listen on")->capture_default_str();
  cmd->add_option("--gt", a->load.ground_truth, "ground truth (trajectory file or dataset folder); default: the run's dataset when it is there");
  cmd->add_option("--camera", a->load.camera, "dataset camera of the ground truth (default: the run's)");
  cmd->add_option("--max-points", a->load.max_points, "show at most this many map points (thinned evenly)")->capture_default_str();
  cmd->add_option("--three-dir", a->server.page.three_dir, "where three.js is (Debian's libjs-three)")->capture_default_str();
  cmd->callback([a, &exit_code]() { exit_code = runView(*a); });
});

}  // namespace
}  // namespace dsmloop::app
