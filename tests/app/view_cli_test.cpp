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
