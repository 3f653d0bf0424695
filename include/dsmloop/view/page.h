#pragma once
// The viewer's HTML page (docs/view.md): src/view/assets/viewer.html and viewer.js with three.js
// and its OrbitControls (Debian's libjs-three) inlined, so that the page needs no network and no
// other file.
#include <string>

#include <nlohmann/json.hpp>

namespace dsmloop::view {

struct PageOptions {
  /// Where three.js is: DIR/build/three.min.js and DIR/examples/js/controls/OrbitControls.js.
  std::string three_dir = "/usr/share/javascript/three";
};

/// The page. With a scene (sceneToJson) it is self-contained (`dsmloop view --html`); without one
/// it fetches `scene.json` from where it was served and follows `events` (the server's mode).
/// Throws InputError when three.js is not found.
std::string viewerPage(const nlohmann::json* scene, const PageOptions& options = {});

/// JSON text that is safe inside an HTML <script> element ("</" written as "<\/").
std::string scriptSafeJson(const nlohmann::json& j);

}  // namespace dsmloop::view
