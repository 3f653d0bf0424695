#include "dsmloop/view/page.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "assets.h"
#include "dsmloop/util/error.h"

namespace dsmloop::view {

namespace {

std::string readThree(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw InputError(path, "three.js not found (Debian: apt-get install libjs-three; or give its folder with --three-dir)");
  std::ostringstream s;
  s << in.rdbuf();
  const std::string text = s.str();
  if (text.find("</script") != std::string::npos) throw InputError(path, "cannot be inlined in a page (holds '</script')");
  return text;
}

}  // namespace

std::string scriptSafeJson(const nlohmann::json& j) {
  const std::string text = j.dump();
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    // "</" only occurs inside JSON strings, where "<\/" reads back the same.
    if (text[i] == '<' && i + 1 < text.size() && text[i + 1] == '/') out += "<\\";
    else out += text[i];
  }
  return out;
}

std::string viewerPage(const nlohmann::json* scene, const PageOptions& options) {
  const std::filesystem::path dir(options.three_dir);
  std::string scripts;
  scripts += "<script>\n" + readThree((dir / "build" / "three.min.js").string()) + "\n</script>\n";
  scripts += "<script>\n" + readThree((dir / "examples" / "js" / "controls" / "OrbitControls.js").string()) + "\n</script>\n";
  if (scene) scripts += "<script>window.DSMLOOP_SCENE = " + scriptSafeJson(*scene) + ";</script>\n";
  scripts += std::string("<script>\n") + assets::kViewerJs + "\n</script>\n";
  std::string page = assets::kViewerHtml;
  const std::string mark = "<!--dsmloop:scripts-->";
  const size_t at = page.find(mark);
  page.replace(at, mark.size(), scripts);
  return page;
}

}  // namespace dsmloop::view
