// The viewer's scene files, JSON, page and server (src/view); the page in a real browser is
// browser_test.cpp.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "dsmloop/geometry/sim3.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/util/error.h"
#include "dsmloop/view/page.h"
#include "dsmloop/view/scene.h"
#include "dsmloop/view/server.h"
#include "view_fixture.h"

// After Eigen: <resolv.h> (through httplib.h) defines _res, a parameter name of Eigen's.
#include <httplib.h>

namespace {
namespace fs = std::filesystem;
using namespace dsmloop;
using namespace dsmloop::view;
using dsmloop::testing::FakeRun;
using dsmloop::testing::decodeBase64;

TEST(Base64, Rfc4648Vectors) {
  const std::pair<std::string, std::string> v[] = {{"", ""}, {"f", "Zg=="}, {"fo", "Zm8="}, {"foo", "Zm9v"},
                                                   {"foob", "Zm9vYg=="}, {"fooba", "Zm9vYmE="}, {"foobar", "Zm9vYmFy"}};
  for (const auto& [in, out] : v) {
    EXPECT_EQ(base64(in.data(), in.size()), out) << in;
    EXPECT_EQ(decodeBase64(out), in);
  }
}

TEST(ViewScene, ReadsARunFolder) {
  FakeRun run("view_scene");
  const ViewScene s = loadViewScene(run.dir.string());
  EXPECT_EQ(s.points.size(), run.points);
  EXPECT_EQ(s.keyframes.size(), run.keyframes);
  EXPECT_EQ(s.trajectory.size(), run.frames);
  // loops.csv has 3 rows: two accepted, one rejected.
  ASSERT_EQ(s.loops.size(), 2u);
  EXPECT_EQ(s.loops[0], std::make_pair(9, 1));
  EXPECT_EQ(s.loops[1], std::make_pair(11, 0));
  // The window: the last 4 keyframes (run.json window_t_ns).
  ASSERT_EQ(s.window.size(), 4u);
  EXPECT_EQ(s.window.front(), static_cast<int>(run.keyframes) - 4);
  EXPECT_EQ(s.covisible, std::vector<int>({1, 2}));
  EXPECT_EQ(s.camera.width, 640);
  EXPECT_DOUBLE_EQ(s.camera.fx, 500.0);
  EXPECT_EQ(s.points[3], dsmloop::testing::fakePointOf(3).cast<float>());
  EXPECT_EQ(s.grey[3], static_cast<uint8_t>(3 % 256));
  // run.json names a dataset that is not there: no ground truth, and the page says why.
  EXPECT_TRUE(s.ground_truth.empty());
  EXPECT_NE(s.ground_truth_note.find("not there"), std::string::npos) << s.ground_truth_note;
}

TEST(ViewScene, GroundTruthIsAlignedOntoTheTrajectory) {
  FakeRun run("view_gt");
  // The ground truth: the trajectory in another frame and scale (x2.5, turned, moved).
  const Trajectory est = readTrajectory((run.dir / "trajectory.txt").string());
  const Sim3 S(Quat(Eigen::AngleAxisd(0.7, Vec3(0.2, 1, 0.1).normalized())), Vec3(4, -2, 7), 2.5);
  Trajectory gt;
  for (size_t i = 0; i < est.size(); ++i)
    gt.push_back(est.t_ns[i], SE3(S.quat() * est.T_world_cam[i].quat(), S * est.T_world_cam[i].translation()));
  writeTrajectory((run.dir / "gt.txt").string(), gt, TrajectoryFormat::Tum);
  ViewLoadOptions o;
  o.ground_truth = (run.dir / "gt.txt").string();
  const ViewScene s = loadViewScene(run.dir.string(), o);
  ASSERT_EQ(s.ground_truth.size(), est.size());
  for (size_t i = 0; i < est.size(); ++i)
    EXPECT_LT((s.ground_truth.T_world_cam[i].translation() - est.T_world_cam[i].translation()).norm(), 1e-6) << i;
  EXPECT_NE(s.ground_truth_note.find("aligned"), std::string::npos);
  // A ground truth asked for that does not match in time is an error, not an empty layer.
  Trajectory late;
  for (size_t i = 0; i < gt.size(); ++i) late.push_back(gt.t_ns[i] + 1000000000000LL, gt.T_world_cam[i]);
  writeTrajectory((run.dir / "late.txt").string(), late, TrajectoryFormat::Tum);
  o.ground_truth = (run.dir / "late.txt").string();
  EXPECT_THROW(loadViewScene(run.dir.string(), o), InputError);
}

TEST(ViewScene, BadFoldersAndFilesAreOneLineErrors) {
  FakeRun run("view_bad");
  EXPECT_THROW(loadViewScene((run.dir / "nope").string()), InputError);
  fs::remove(run.dir / "keyframes.txt");
  try {
    loadViewScene(run.dir.string());
    FAIL() << "no keyframes.txt accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("keyframes.txt"), std::string::npos) << e.what();
  }
  std::vector<Eigen::Vector3f> p;
  std::vector<uint8_t> g;
  const fs::path ply = run.dir / "b.ply";
  std::ofstream(ply) << "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n";
  EXPECT_THROW(readPlyPoints(ply.string(), p, g), InputError);
  std::ofstream(ply) << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n";
  try {
    readPlyPoints(ply.string(), p, g);
    FAIL() << "truncated PLY accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  std::ofstream(ply) << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 nan 3\n";
  EXPECT_THROW(readPlyPoints(ply.string(), p, g), InputError);
  std::ofstream(ply) << "ply\nformat ascii 1.0\nelement vertex 2\nproperty float y\nproperty float z\nproperty float x\nend_header\n1 2 3\n4 5 6\n";
  readPlyPoints(ply.string(), p, g);  // property order is the header's
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[1], Eigen::Vector3f(6, 4, 5));
  const fs::path csv = run.dir / "l.csv";
  std::ofstream(csv) << "query_kf,match_kf\n1,2\n";
  EXPECT_THROW(readAcceptedLoops(csv.string()), InputError);
}

TEST(ViewScene, ThinsPointsBeyondTheLimit) {
  FakeRun run("view_thin");
  ViewLoadOptions o;
  o.max_points = 100;
  const ViewScene s = loadViewScene(run.dir.string(), o);
  EXPECT_EQ(s.points.size(), 100u);
  EXPECT_EQ(s.grey.size(), 100u);
}

TEST(ViewScene, JsonHoldsEveryLayer) {
  FakeRun run("view_json");
  const ViewScene s = loadViewScene(run.dir.string());
  const nlohmann::json j = sceneToJson(s);
  EXPECT_EQ(j["format"], "dsmloop-view");
  EXPECT_EQ(j["version"], 1);
  EXPECT_EQ(j["points"]["count"], run.points);
  const std::string xyz = decodeBase64(j["points"]["xyz"].get<std::string>());
  ASSERT_EQ(xyz.size(), run.points * 12);
  float p3[3];
  std::memcpy(p3, xyz.data() + 3 * 12, 12);
  EXPECT_EQ(Eigen::Vector3f(p3[0], p3[1], p3[2]), dsmloop::testing::fakePointOf(3).cast<float>());
  const std::string pose = decodeBase64(j["keyframes"]["pose"].get<std::string>());
  ASSERT_EQ(pose.size(), run.keyframes * 7 * 4);
  float q[7];
  std::memcpy(q, pose.data() + 2 * 28, 28);  // keyframe 2: at x = 0.2, unit quaternion
  EXPECT_FLOAT_EQ(q[0], static_cast<float>(s.keyframes.T_world_cam[2].translation().x()));
  EXPECT_NEAR(q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6], 1.0, 1e-6);
  EXPECT_EQ(j["loops"].size(), 2u);
  EXPECT_EQ(j["window"].size(), 4u);
  EXPECT_EQ(j["covisible"], nlohmann::json::array({1, 2}));
  EXPECT_TRUE(j["current"].is_null());
  EXPECT_EQ(j["tracked"]["count"], 0u);
  // A live scene's tracked points: float32 triples as the map points.
  ViewScene live = s;
  live.current = SE3();
  live.tracked = {Eigen::Vector3f(1, 2, 3), Eigen::Vector3f(-4, 5.5f, 6)};
  const nlohmann::json lj = sceneToJson(live);
  EXPECT_EQ(lj["tracked"]["count"], 2u);
  const std::string tr = decodeBase64(lj["tracked"]["xyz"].get<std::string>());
  ASSERT_EQ(tr.size(), 24u);
  float t1[3];
  std::memcpy(t1, tr.data() + 12, 12);
  EXPECT_EQ(Eigen::Vector3f(t1[0], t1[1], t1[2]), Eigen::Vector3f(-4, 5.5f, 6));
}

TEST(ViewPage, InlinesThreeAndTheScene) {
  FakeRun run("view_page");
  ViewScene s = loadViewScene(run.dir.string());
  s.title = "a </script><script>alert(1)</script> title";
  const nlohmann::json j = sceneToJson(s);
  const std::string page = viewerPage(&j);
  EXPECT_NE(page.find("window.DSMLOOP_SCENE = "), std::string::npos);
  EXPECT_NE(page.find("OrbitControls"), std::string::npos);
  EXPECT_NE(page.find("dsmloopViewer"), std::string::npos);
  EXPECT_EQ(page.find("</script><script>alert"), std::string::npos) << "the title closed the script element";
  // The embedded JSON reads back to the scene.
  EXPECT_EQ(nlohmann::json::parse(scriptSafeJson(j)), j);
  // Without a scene: the server's page, which fetches scene.json.
  const std::string served = viewerPage(nullptr);
  EXPECT_EQ(served.find("window.DSMLOOP_SCENE = "), std::string::npos);
  PageOptions none;
  none.three_dir = (run.dir / "no_three").string();
  try {
    viewerPage(&j, none);
    FAIL() << "a page without three.js";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("libjs-three"), std::string::npos) << e.what();
  }
}

TEST(ViewServer, ServesPageSceneAndEvents) {
  ServerOptions o;
  o.port = 0;  // any free port
  ViewServer server(o);
  ASSERT_GT(server.port(), 0);
  EXPECT_EQ(server.address(), "http://127.0.0.1:" + std::to_string(server.port()) + "/");
  httplib::Client client("127.0.0.1", server.port());
  client.set_read_timeout(5, 0);
  auto page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_NE(page->body.find("dsmloopViewer"), std::string::npos);
  auto none = client.Get("/scene.json");
  ASSERT_TRUE(none);
  EXPECT_EQ(none->body, "null");
  const nlohmann::json scene = {{"format", "dsmloop-view"}, {"version", 1}, {"n", 7}};
  server.publish(scene);
  EXPECT_EQ(server.version(), 1);
  auto got = client.Get("/scene.json");
  ASSERT_TRUE(got);
  EXPECT_EQ(nlohmann::json::parse(got->body), scene);
  // The event stream announces the version at once, then each new one.
  std::string events;
  httplib::Client sse("127.0.0.1", server.port());
  sse.set_read_timeout(5, 0);
  std::thread later([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    server.publish(scene);
  });
  (void)sse.Get("/events", [&](const char* data, size_t n) {
    events.append(data, n);
    return events.find("data: 2\n\n") == std::string::npos;  // stop reading after version 2
  });
  later.join();
  EXPECT_NE(events.find("data: 1\n\n"), std::string::npos) << events;
  EXPECT_NE(events.find("data: 2\n\n"), std::string::npos) << events;
  const auto t0 = std::chrono::steady_clock::now();
  server.stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
}

TEST(ViewServer, PortInUseIsAnError) {
  ServerOptions o;
  o.port = 0;
  ViewServer first(o);
  ServerOptions same;
  same.port = first.port();
  try {
    ViewServer second(same);
    FAIL() << "bound a port in use";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(std::to_string(first.port())), std::string::npos) << e.what();
  }
}

}  // namespace
