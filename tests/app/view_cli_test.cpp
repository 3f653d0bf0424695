// `dsmloop view` through the built program: the HTML file of a real run (rendered sequence, run,
// view), the server's address and Ctrl-C, bad folders.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <regex>
#include <string>
#include <vector>

#include "../view/browser.h"
#include "../view/view_fixture.h"
#include "cli_runner.h"

// After Eigen: <resolv.h> (through httplib.h) defines _res, a parameter name of Eigen's.
#include <httplib.h>

namespace {
namespace fs = std::filesystem;
using dsmloop::testing::FakeRun;
using dsmloop::testing::runDsmloop;
using dsmloop::testing::slurpFile;

TEST(ViewCli, HtmlOfARealRunHoldsItsMap) {
  const fs::path dir = fs::temp_directory_path() / ("dsmloop_view_cli_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto synth = runDsmloop("synth --scene room --trajectory circle --frames 90 --seed 4 --pinhole --out " + (dir / "seq").string());
  ASSERT_EQ(synth.code, 0) << synth.out;
  const auto run = runDsmloop("run " + (dir / "seq").string() + " --out " + (dir / "out").string() + " --no-progress");
  ASSERT_EQ(run.code, 0) << run.out;
  const auto view = runDsmloop("view " + (dir / "out").string() + " --html " + (dir / "view.html").string(), false);
  ASSERT_EQ(view.code, 0) << view.err;
  const nlohmann::json rj = nlohmann::json::parse(slurpFile(dir / "out" / "run.json"));
  // The summary line counts what the page holds: every point and keyframe of the run, the window,
  // and the rendered sequence's ground truth found through run.json (aligned).
  const std::string expect = "view: " + std::to_string(rj["points"].get<size_t>()) + " points, " +
                             std::to_string(rj["keyframes"].get<size_t>()) + " keyframes (" +
                             std::to_string(rj["window_t_ns"].size()) + " in the window)";
  EXPECT_NE(view.err.find(expect), std::string::npos) << view.err << "\nexpected: " << expect;
  EXPECT_NE(view.err.find("Sim(3)-aligned"), std::string::npos) << view.err;
  EXPECT_GT(rj["window_t_ns"].size(), 0u);
  EXPECT_EQ(rj["camera"]["refined"]["width"].get<int>() > 0, true);
  const std::string page = slurpFile(dir / "view.html");
  EXPECT_NE(page.find("window.DSMLOOP_SCENE = "), std::string::npos);
  fs::remove_all(dir);
}

TEST(ViewCli, ServesUntilCtrlC) {
  FakeRun fake("view_cli_serve");
  int out[2];
  ASSERT_EQ(::pipe(out), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(out[1], 1);
    ::close(out[0]);
    ::close(out[1]);
    const std::string bin = DSMLOOP_BINARY, dir = fake.dir.string();
    ::execl(bin.c_str(), bin.c_str(), "view", dir.c_str(), "--port", "0", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(out[1]);
  std::string line;
  char c;
  while (::read(out[0], &c, 1) == 1 && c != '\n') line += c;
  std::smatch m;
  ASSERT_TRUE(std::regex_match(line, m, std::regex(R"(http://127\.0\.0\.1:(\d+)/)"))) << "first line: " << line;
  httplib::Client client("127.0.0.1", std::stoi(m[1]));
  auto scene = client.Get("/scene.json");
  ASSERT_TRUE(scene);
  const nlohmann::json j = nlohmann::json::parse(scene->body);
  EXPECT_EQ(j["points"]["count"], fake.points);
  EXPECT_EQ(j["finished"], true);
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ::close(out[0]);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

/// Starts `dsmloop ARGS` with its stderr on a pipe; returns the pid and the read end.
pid_t spawn(const std::vector<std::string>& args, int& err_fd) {
  int fds[2];
  if (::pipe(fds) != 0) return -1;
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(fds[1], 2);
    ::close(fds[0]);
    ::close(fds[1]);
    static const std::string bin = DSMLOOP_BINARY;
    std::vector<char*> argv{const_cast<char*>(bin.c_str())};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(bin.c_str(), argv.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  err_fd = fds[0];
  return pid;
}

/// Reads lines from fd (appending them to `log`) until one matches; returns the match's group 1.
std::string readUntil(int fd, const std::regex& re, std::string& log) {
  std::string line;
  char c;
  while (::read(fd, &c, 1) == 1) {
    log += c;
    if (c != '\n') {
      line += c;
      continue;
    }
    std::smatch m;
    if (std::regex_search(line, m, re)) return m[1];
    line.clear();
  }
  return "";
}

// The live page in a real browser: it follows the run while it goes and ends with the final map,
// whose numbers the page's state must hold.
TEST(ViewCli, LiveRunInABrowser) {
  if (dsmloop::testing::chromiumPath().empty()) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const fs::path dir = fs::temp_directory_path() / ("dsmloop_view_live_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  const auto synth = runDsmloop("synth --scene room --trajectory circle --frames 150 --seed 5 --pinhole --out " + (dir / "seq").string());
  ASSERT_EQ(synth.code, 0) << synth.out;
  int err = -1;
  const pid_t pid = spawn({"run", (dir / "seq").string(), "--out", (dir / "out").string(), "--no-progress", "--view", "--view-port",
                           "0", "--view-wait"},
                          err);
  ASSERT_GT(pid, 0);
  std::string log;
  const std::string address = readUntil(err, std::regex(R"(view: serving the live map on (http://127\.0\.0\.1:\d+/))"), log);
  ASSERT_FALSE(address.empty()) << log;
  // Chromium returns once the page has drawn the final scene and closed its event stream.
  const std::string dom = dsmloop::testing::runChromium(address, "--dump-dom", dir / "profile");
  const std::string waiting = readUntil(err, std::regex(R"(view: the run has ended; its map stays on (\S+))"), log);
  EXPECT_EQ(waiting, address) << log;
  ::kill(pid, SIGINT);
  std::string rest;
  char buf[4096];
  for (ssize_t n; (n = ::read(err, buf, sizeof buf)) > 0;) log.append(buf, static_cast<size_t>(n));
  ::close(err);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status)) << log;
  EXPECT_EQ(WEXITSTATUS(status), 0) << log;
  const nlohmann::json st = dsmloop::testing::pageState(dom);
  ASSERT_TRUE(st.is_object()) << "no page state in the DOM";
  const nlohmann::json rj = nlohmann::json::parse(slurpFile(dir / "out" / "run.json"));
  EXPECT_EQ(st["error"], nullptr) << st.dump();
  EXPECT_TRUE(st["finished"].get<bool>()) << st.dump();
  EXPECT_GE(st["updates"].get<int>(), 2) << "the page saw no live update: " << st.dump();
  EXPECT_EQ(st["points"], rj["points"]) << st.dump();
  EXPECT_EQ(st["keyframes"], rj["keyframes"]) << st.dump();
  EXPECT_EQ(st["window"], rj["window_t_ns"].size()) << st.dump();
  EXPECT_EQ(st["covisible"], rj["covisible_t_ns"].size()) << st.dump();
  EXPECT_GT(st["window"].get<int>(), 1) << st.dump();
  EXPECT_EQ(st["loops"], rj["loops"]["accepted"]) << st.dump();
  EXPECT_EQ(st["trajectory"], rj["frames_tracked"]) << st.dump();
  // The last frame and the points it was tracked against (the reference's, in its view).
  EXPECT_TRUE(st["current"].get<bool>()) << st.dump();
  EXPECT_GT(st["tracked"].get<int>(), 200) << st.dump();
  fs::remove_all(dir);
}

TEST(ViewCli, BadFoldersAreOneLineErrors) {
  FakeRun fake("view_cli_bad");
  auto r = runDsmloop("view " + (fake.dir / "missing").string(), false);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("dsmloop: error:"), std::string::npos) << r.err;
  fs::remove(fake.dir / "keyframes.txt");
  r = runDsmloop("view " + fake.dir.string() + " --html " + (fake.dir / "v.html").string(), false);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("keyframes.txt"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(fake.dir / "v.html"));
}

}  // namespace
