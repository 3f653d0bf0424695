// Map files (system/map_file.h): a map written and read back is the same map, field by field, and
// gives the same database queries; anything but a whole map file of this version is one error.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "dsmloop/io/photometric.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/util/error.h"

namespace {
namespace fs = std::filesystem;
using namespace dsmloop;

struct Fixture {
  Map map;
  KeyframeDatabase db;
  PinholeCamera cam{64, 48, 50.5, 51.25, 31.5, 23.75};
  fs::path dir;

  Fixture() {
    dir = fs::temp_directory_path() / ("dsmloop_map_file_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> U(0.f, 1.f);
    for (int i = 0; i < 5; ++i) {
      auto k = std::make_unique<Keyframe>();
      k->id = i;
      k->frame_index = static_cast<size_t>(3 * i + 1);
      k->t_ns = 1000000000LL * i + 17;
      k->T_world_cam = SE3(Quat(Eigen::AngleAxisd(0.1 * i, Vec3(0.3, 1, 0.2).normalized())), Vec3(0.1 * i, -0.2, 0.05 * i * i));
      k->light = {0.01 * i, -2.0 + i};
      k->exposure = 1.0 + 0.5 * i;
      k->fixed = i < 3;
      k->last_used = static_cast<size_t>(i + 2);
      k->segment = i < 4 ? 0 : 1;
      cv::Mat img(cam.height, cam.width, i == 2 || i == 3 ? CV_32FC1 : CV_8UC1);
      cv::randu(img, 0, 255);
      if (i == 3) img = quantiseIrradiance(img);  // calibrated irradiance: kept as a 16-bit PNG
      if (i == 4) k->image = img;  // still in the window: image, no compact form yet
      else k->compact_image = CompactImage::encode(img);
      for (int c = 0; c < 3; ++c) {
        KeyframeCorner kc;
        kc.u = 10 * U(rng), kc.v = 10 * U(rng), kc.angle = U(rng), kc.octave = c;
        kc.descriptor = {rng(), rng(), rng(), uint64_t(rng()) << 32};
        k->corners.push_back(kc);
      }
      for (int p = 0; p < 20 + i; ++p) {
        MapPoint mp;
        mp.u = 60 * U(rng), mp.v = 40 * U(rng), mp.idepth = 0.1f + U(rng);
        for (float& x : mp.intensity) x = 255 * U(rng);
        for (float& x : mp.weight) x = U(rng);
        mp.grad_sq = 1000 * U(rng);
        mp.is_corner = p < 3;
        mp.corner_index = p < 3 ? p : -1;
        mp.outlier = p == 7;
        mp.observations = p % 4;
        k->points.push_back(mp);
      }
      if (i > 1) k->place_candidates = {{0, 0.5}, {i - 1, 0.25}};
      BowVector bow;
      for (uint32_t w = 0; w < 6; ++w) bow.emplace_back(static_cast<WordId>(w * 7 + i), 0.1f * (w + 1));
      db.add(i, bow);
      map.addKeyframe(std::move(k));
    }
  }
  ~Fixture() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  fs::path save() {
    const fs::path f = dir / "a.map";
    writeMapFile(f.string(), map, cam, &db, 0x1234, {{4, 0}, {3, 1}});
    return f;
  }
};

std::vector<char> slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void spit(const fs::path& p, const std::vector<char>& b) { std::ofstream(p, std::ios::binary).write(b.data(), static_cast<std::streamsize>(b.size())); }

TEST(MapFile, RoundTripIsExact) {
  Fixture f;
  const MapFile m = readMapFile(f.save().string());
  EXPECT_EQ(m.camera.width, f.cam.width);
  EXPECT_EQ(m.camera.fx, f.cam.fx);
  EXPECT_EQ(m.camera.cy, f.cam.cy);
  EXPECT_EQ(m.vocabulary_fingerprint, 0x1234u);
  ASSERT_EQ(m.keyframes.size(), f.map.size());
  for (size_t i = 0; i < f.map.size(); ++i) {
    const Keyframe &a = f.map.keyframe(i), &b = *m.keyframes[i];
    EXPECT_EQ(b.id, a.id);
    EXPECT_EQ(b.frame_index, a.frame_index);
    EXPECT_EQ(b.t_ns, a.t_ns);
    EXPECT_EQ(b.T_world_cam.translation(), a.T_world_cam.translation());
    EXPECT_EQ(b.T_world_cam.quat().coeffs(), a.T_world_cam.quat().coeffs());
    EXPECT_EQ(b.light.a, a.light.a);
    EXPECT_EQ(b.light.b, a.light.b);
    EXPECT_EQ(b.exposure, a.exposure);
    EXPECT_EQ(b.fixed, a.fixed);
    EXPECT_EQ(b.segment, a.segment);
    EXPECT_TRUE(b.dormant());
    const cv::Mat ia = a.imageOrDecoded(), ib = b.imageOrDecoded();
    ASSERT_EQ(ib.type(), ia.type()) << i;
    EXPECT_EQ(cv::norm(ia, ib, cv::NORM_INF), 0.0) << i;
    ASSERT_EQ(b.points.size(), a.points.size());
    for (size_t p = 0; p < a.points.size(); ++p) {
      const MapPoint &x = a.points[p], &y = b.points[p];
      EXPECT_EQ(std::memcmp(&x.u, &y.u, sizeof(float) * (3 + 2 * kPatternSize + 1)), 0) << i << " " << p;
      EXPECT_EQ(y.is_corner, x.is_corner);
      EXPECT_EQ(y.corner_index, x.corner_index);
      EXPECT_EQ(y.outlier, x.outlier);
      EXPECT_EQ(y.observations, x.observations);
    }
    ASSERT_EQ(b.corners.size(), a.corners.size());
    for (size_t c = 0; c < a.corners.size(); ++c) {
      EXPECT_EQ(b.corners[c].descriptor, a.corners[c].descriptor);
      EXPECT_EQ(b.corners[c].u, a.corners[c].u);
      EXPECT_EQ(b.corners[c].octave, a.corners[c].octave);
    }
    EXPECT_EQ(b.place_candidates, a.place_candidates);
  }
  EXPECT_EQ(m.loops, (std::vector<std::pair<int, int>>{{4, 0}, {3, 1}}));
  // The database made again from the file answers every query as the original does.
  KeyframeDatabase again;
  for (const auto& [id, bow] : m.database) again.add(id, bow);
  ASSERT_EQ(again.size(), f.db.size());
  for (int i = 0; i < 5; ++i) {
    const auto qa = f.db.query(f.db.bow(i), {}, 0.0, [&](KeyframeId id) { return id == i; });
    const auto qb = again.query(again.bow(i), {}, 0.0, [&](KeyframeId id) { return id == i; });
    ASSERT_EQ(qa.size(), qb.size());
    for (size_t k = 0; k < qa.size(); ++k) {
      EXPECT_EQ(qa[k].id, qb[k].id);
      EXPECT_EQ(qa[k].score, qb[k].score);
    }
  }
}

TEST(MapFile, RefusesWhatIsNotAWholeMapFile) {
  Fixture f;
  const fs::path good = f.save(), bad = f.dir / "bad.map";
  const std::vector<char> bytes = slurp(good);
  auto expectRefused = [&](const std::vector<char>& b, const std::string& words) {
    spit(bad, b);
    try {
      readMapFile(bad.string());
      ADD_FAILURE() << "accepted: " << words;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos) << e.what();
    }
  };
  expectRefused({}, "not a dsmloop map file");
  expectRefused(std::vector<char>(bytes.begin(), bytes.begin() + 20), "truncated map file");
  for (size_t cut : {bytes.size() - 1, bytes.size() / 2, size_t(40)})
    expectRefused(std::vector<char>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(cut)), "truncated");
  std::vector<char> flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  expectRefused(flipped, "checksum mismatch");
  std::vector<char> version = bytes;
  version[8] = 9;
  expectRefused(version, "version 9");
  std::vector<char> foreign = bytes;
  std::memcpy(foreign.data(), "\x89PNG\r\n\x1a\n", 8);
  expectRefused(foreign, "not a dsmloop map file");
  std::vector<char> longer = bytes;  // bytes after the end: the header's length does not match
  longer.push_back(0);
  expectRefused(longer, "longer than its header says");
  EXPECT_THROW(readMapFile((f.dir / "none.map").string()), InputError);
}

TEST(MapFile, PayloadNumbersAreChecked) {
  // A payload with a valid checksum but a point behind its camera: refused by the reader's checks.
  Fixture f;
  f.map.keyframe(1).points[2].idepth = -0.5f;
  const fs::path p = f.save();
  try {
    readMapFile(p.string());
    FAIL() << "a negative inverse depth accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("inverse depth"), std::string::npos) << e.what();
  }
  Fixture g;
  g.map.keyframe(2).points[0].corner_index = 99;  // a corner that is not there
  try {
    readMapFile(g.save().string());
    FAIL() << "a corner index beyond the corners accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("corner"), std::string::npos) << e.what();
  }
}

}  // namespace
