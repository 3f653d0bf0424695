#pragma once
// Headless chromium for the viewer's tests: runs it on a page and reads the page's state from the
// DOM it dumps (<pre id="dsmloop-state">, written by src/view/assets/viewer.js).
#include <unistd.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

namespace dsmloop::testing {

namespace fs = std::filesystem;

inline std::string chromiumPath() {
  const char* env = std::getenv("DSMLOOP_CHROMIUM");
  const std::string p = env && *env ? env : "/usr/bin/chromium";
  return ::access(p.c_str(), X_OK) == 0 ? p : "";
}

/// Runs headless chromium on url with extra arguments; returns its standard output.
inline std::string runChromium(const std::string& url, const std::string& extra, const fs::path& profile) {
  fs::remove_all(profile);
  fs::create_directories(profile);
  // The flags keep chromium off the network (this machine's is closed) and give it WebGL without
  // a GPU; a fresh profile each time. The bound is for a page that never settles: a live run
  // under ThreadSanitizer on one CPU takes minutes.
  const std::string cmd = "timeout 900 '" + chromiumPath() +
                          "' --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
                          "--disable-background-networking --disable-component-update --disable-sync "
                          "--enable-unsafe-swiftshader --use-angle=swiftshader --virtual-time-budget=5000 "
                          "--user-data-dir='" + profile.string() + "' " + extra + " '" + url + "' 2>/dev/null";
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return out;
  std::array<char, 65536> buf;
  for (size_t n; (n = std::fread(buf.data(), 1, buf.size(), p)) > 0;) out.append(buf.data(), n);
  ::pclose(p);
  return out;
}

/// The page's state as the DOM shows it.
inline nlohmann::json pageState(const std::string& dom) {
  const std::string open = "id=\"dsmloop-state\"";
  size_t at = dom.find(open);
  if (at == std::string::npos) return nullptr;
  at = dom.find('>', at);
  const size_t end = dom.find("</pre>", at);
  if (at == std::string::npos || end == std::string::npos) return nullptr;
  return nlohmann::json::parse(dom.substr(at + 1, end - at - 1), nullptr, false);
}

}  // namespace dsmloop::testing
