#pragma once
// The viewer's HTTP server (docs/view.md), bound to localhost: `/` the page, `/scene.json` the
// newest scene, `/events` server-sent events that announce each new scene's version (the page
// then fetches it when it has drawn the last one: a slow browser skips versions, the publisher
// never waits). Built on cpp-httplib (Debian's libcpp-httplib-dev).
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "dsmloop/view/page.h"

namespace dsmloop::view {

struct ServerOptions {
  std::string host = "127.0.0.1";  ///< localhost only unless asked otherwise
  int port = 8080;                 ///< 0: any free port
  PageOptions page;
};

class ViewServer {
 public:
  /// Binds and starts serving in its own threads. Throws InputError when the port cannot be bound
  /// (in use, or not allowed) or three.js is not found.
  explicit ViewServer(const ServerOptions& options);
  ~ViewServer();  ///< stops
  ViewServer(const ViewServer&) = delete;
  ViewServer& operator=(const ViewServer&) = delete;

  int port() const;
  std::string address() const;  ///< "http://127.0.0.1:8080/"
  /// Replaces the scene (sceneToJson) and announces it. Cheap for the caller: the text is made here,
  /// in the calling thread, and swapped in under a short lock.
  void publish(const nlohmann::json& scene);
  /// Versions published so far.
  long version() const;
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dsmloop::view
