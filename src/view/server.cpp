#include "dsmloop/view/server.h"

#include <httplib.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "dsmloop/util/error.h"

namespace dsmloop::view {

struct ViewServer::Impl {
  httplib::Server http;
  std::thread thread;
  std::string host;
  int port = 0;
  std::string page;
  mutable std::mutex mutex;
  std::condition_variable changed;
  std::shared_ptr<const std::string> scene = std::make_shared<const std::string>("null");
  long version = 0;
  bool stopping = false;
};

ViewServer::ViewServer(const ServerOptions& options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.page = viewerPage(nullptr, options.page);
  m.host = options.host;
  m.http.Get("/", [&m](const httplib::Request&, httplib::Response& res) { res.set_content(m.page, "text/html; charset=utf-8"); });
  m.http.Get("/scene.json", [&m](const httplib::Request&, httplib::Response& res) {
    std::shared_ptr<const std::string> s;
    {
      std::lock_guard<std::mutex> lock(m.mutex);
      s = m.scene;
    }
    res.set_header("Cache-Control", "no-store");
    res.set_content(*s, "application/json");
  });
  m.http.Get("/events", [&m](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-store");
    auto seen = std::make_shared<long>(-1);
    res.set_chunked_content_provider("text/event-stream", [&m, seen](size_t, httplib::DataSink& sink) {
      std::unique_lock<std::mutex> lock(m.mutex);
      // Wake for a new version, for the end, or every 10 s for a comment line that finds a closed
      // connection (the write fails and the handler ends).
      m.changed.wait_for(lock, std::chrono::seconds(10), [&] { return m.stopping || m.version != *seen; });
      if (m.stopping) return false;
      std::string msg;
      if (m.version != *seen) {
        *seen = m.version;
        msg = "data: " + std::to_string(m.version) + "\n\n";
      } else {
        msg = ":\n\n";
      }
      lock.unlock();
      return sink.write(msg.data(), msg.size());
    });
  });
  // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, with which a second viewer binds the
  // same port as the first and the two share its requests.
  m.http.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, reinterpret_cast<const char*>(&yes), sizeof yes);
  });
  if (options.port == 0) {
    m.port = m.http.bind_to_any_port(m.host);
    if (m.port <= 0) throw InputError("view: cannot listen on " + m.host + " (any port)");
  } else {
    if (options.port < 0 || options.port > 65535) throw InputError("view: bad port " + std::to_string(options.port));
    if (!m.http.bind_to_port(m.host, options.port))
      throw InputError("view: cannot listen on " + m.host + ":" + std::to_string(options.port) +
                       " (in use? --port 0 takes any free one)");
    m.port = options.port;
  }
  m.thread = std::thread([&m] { m.http.listen_after_bind(); });
  // stop() before the accept loop runs would not end it: wait until it does.
  for (int i = 0; i < 5000 && !m.http.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

ViewServer::~ViewServer() { stop(); }

int ViewServer::port() const { return impl_->port; }

std::string ViewServer::address() const {
  const std::string h = impl_->host == "0.0.0.0" ? "127.0.0.1" : impl_->host;
  return "http://" + h + ":" + std::to_string(impl_->port) + "/";
}

void ViewServer::publish(const nlohmann::json& scene) {
  auto text = std::make_shared<const std::string>(scene.dump());
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->scene = std::move(text);
    ++impl_->version;
  }
  impl_->changed.notify_all();
}

long ViewServer::version() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->version;
}

void ViewServer::stop() {
  if (!impl_) return;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    if (impl_->stopping && !impl_->thread.joinable()) return;
    impl_->stopping = true;
  }
  impl_->changed.notify_all();
  impl_->http.stop();
  if (impl_->thread.joinable()) impl_->thread.join();
}

}  // namespace dsmloop::view
