// Written datasets: byte-identical for the same seed (whatever the thread count), different for
// another seed, readable by the io readers, and errors reported as InputError.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include <opencv2/imgcodecs.hpp>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/trajectory.h"
#include "dsmloop/synth/synth.h"
#include "test_helpers.h"

using namespace dsmloop;
using namespace dsmloop::synth;
namespace fs = std::filesystem;

namespace {
std::map<std::string, std::string> readAll(const fs::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream f(e.path(), std::ios::binary);
    files[fs::relative(e.path(), root).string()] = {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  }
  return files;
}
}  // namespace

TEST(SynthDataset, SameSeedGivesByteIdenticalFilesWhateverTheThreads) {
  SynthOptions o = synth_test::fastOptions("corridor", "corridor_laps");
  o.frames = 4;
  o.write_depth = true;
  o.realism.noise_sigma = 2.0;
  o.realism.auto_exposure = true;
  o.realism.motion_blur_samples = 2;
  synth_test::TempDir a("det_a"), b("det_b"), c("det_c");
  renderDataset(o, a.path.string());
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    renderDataset(o, b.path.string());
  }
  const auto fa = readAll(a.path), fb = readAll(b.path);
  ASSERT_EQ(fa.size(), fb.size());
  EXPECT_EQ(fa.size(), 2u * 4u + 6u);  // images, depth maps, 6 metadata files
  for (const auto& [name, bytes] : fa) {
    ASSERT_TRUE(fb.count(name)) << name;
    EXPECT_TRUE(bytes == fb.at(name)) << name << " differs";
  }
  o.seed = 2;
  renderDataset(o, c.path.string());
  const auto fc = readAll(c.path);
  int images_differ = 0;
  for (const auto& [name, bytes] : fa)
    if (name.find("cam0/data/") != std::string::npos && fc.count(name) && fc.at(name) != bytes) ++images_differ;
  EXPECT_EQ(images_differ, 4);
  // The poses depend on the trajectory only, not on the seed.
  EXPECT_EQ(fa.at("groundtruth_tum.txt"), fc.at("groundtruth_tum.txt"));
}

TEST(SynthDataset, RoundTripsThroughTheDatasetReader) {
  SynthOptions o = synth_test::fastOptions("room", "figure8");
  o.frames = 6;
  o.write_depth = true;
  synth_test::TempDir dir("rt");
  const SynthResult r = renderDataset(o, dir.path.string());
  ASSERT_EQ(r.frames, 6u);
  const auto ds = openDataset(dir.path.string());
  ASSERT_EQ(ds->format(), "euroc");
  ASSERT_EQ(ds->size(), 6u);
  const CameraCalibration& c = ds->calibration();
  EXPECT_EQ(c.width, 752);
  EXPECT_EQ(c.height, 480);
  EXPECT_DOUBLE_EQ(c.fx, o.camera.fx);
  EXPECT_DOUBLE_EQ(c.cy, o.camera.cy);
  EXPECT_EQ(c.model, DistortionModel::RadTan);
  ASSERT_EQ(c.distortion.size(), 4u);
  for (size_t i = 0; i < 4; ++i) EXPECT_DOUBLE_EQ(c.distortion[i], o.camera.distortion[i]);
  EXPECT_DOUBLE_EQ(c.rate_hz, 20.0);
  EXPECT_LT((c.T_body_cam.matrix() - Mat4::Identity()).norm(), 1e-12);
  const Synthesizer s(o);
  for (size_t k = 0; k < ds->size(); ++k) {
    EXPECT_EQ(ds->timestampNs(k), o.start_time_ns + static_cast<int64_t>(k) * 50000000);
    const cv::Mat img = ds->loadImage(k);
    const RenderedFrame f = s.renderFrame(k);
    ASSERT_EQ(img.type(), CV_8U);
    EXPECT_EQ(cv::norm(img, f.image, cv::NORM_INF), 0.0) << "frame " << k;
    // Depth maps: 16-bit millimetres.
    const cv::Mat mm = cv::imread((dir.path / "mav0/cam0/depth" / (std::to_string(ds->timestampNs(k)) + ".png")).string(),
                                  cv::IMREAD_UNCHANGED);
    ASSERT_EQ(mm.type(), CV_16U);
    EXPECT_NEAR(mm.at<uint16_t>(240, 376) / 1000.0, f.depth.at<float>(240, 376), 0.0005 + 1e-6);
  }
  const auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  ASSERT_EQ(gt->size(), 6u);
  for (size_t k = 0; k < gt->size(); ++k) {
    EXPECT_EQ(gt->t_ns[k], ds->timestampNs(k));
    EXPECT_LT((gt->T_world_cam[k].translation() - s.pose(k).translation()).norm(), 1e-8);
    EXPECT_LT(so3Log(gt->T_world_cam[k].quat().conjugate() * s.pose(k).quat()).norm(), 1e-8);
  }
  const Trajectory tum = readTrajectory((dir.path / "groundtruth_tum.txt").string());
  ASSERT_EQ(tum.size(), 6u);
  EXPECT_LT((tum.T_world_cam[5].translation() - s.pose(5).translation()).norm(), 1e-8);
  EXPECT_TRUE(fs::exists(dir.path / "synth_config.yaml"));
}

// A realistic sequence carries its response and vignette as TUM monoVO's pcalib.txt and
// vignette.png in the camera folder; the EuRoC reader offers them as the photometric calibration,
// and applying it to a rendered frame recovers the exposed irradiance.
TEST(SynthDataset, RealisticSequenceCarriesItsPhotometricCalibration) {
  SynthOptions o = synth_test::fastOptions("room", "figure8");
  o.frames = 2;
  o.realism.gamma = 1.8;
  o.realism.vignetting = 0.4;
  synth_test::TempDir dir("phot");
  renderDataset(o, dir.path.string());
  ASSERT_TRUE(fs::exists(dir.path / "mav0/cam0/pcalib.txt"));
  ASSERT_TRUE(fs::exists(dir.path / "mav0/cam0/vignette.png"));
  const auto ds = openDataset(dir.path.string());
  const PhotometricCalibration& pc = ds->photometric();
  ASSERT_EQ(pc.inverse_response.size(), 256u);
  for (int i : {0, 64, 128, 200, 255})
    EXPECT_NEAR(pc.inverse_response[static_cast<size_t>(i)], 255.0 * std::pow(i / 255.0, 1.8), 1e-3) << i;
  ASSERT_FALSE(pc.vignette.empty());
  const Synthesizer s(o);
  const cv::Mat V = s.renderer().vignette(0.4);
  double worst = 0;
  for (int y = 0; y < V.rows; y += 37)
    for (int x = 0; x < V.cols; x += 41) worst = std::max(worst, std::abs(static_cast<double>(pc.vignette.at<float>(y, x) - V.at<float>(y, x))));
  EXPECT_LT(worst, 1e-4);  // 16-bit file
  // Without gamma and vignetting there is nothing to write.
  SynthOptions plain = synth_test::fastOptions("room", "figure8");
  plain.frames = 2;
  synth_test::TempDir dir2("phot_plain");
  renderDataset(plain, dir2.path.string());
  EXPECT_FALSE(fs::exists(dir2.path / "mav0/cam0/pcalib.txt"));
  EXPECT_TRUE(openDataset(dir2.path.string())->photometric().empty());
}

TEST(SynthDataset, ErrorsAreInputErrors) {
  SynthOptions o = synth_test::fastOptions();
  o.frames = 0;
  EXPECT_THROW(Synthesizer{o}, InputError);
  o = synth_test::fastOptions();
  o.scene.name = "castle";
  EXPECT_THROW(Synthesizer{o}, InputError);
  o = synth_test::fastOptions();
  o.realism.gamma = 0;
  EXPECT_THROW(Synthesizer{o}, InputError);
  o = synth_test::fastOptions();
  o.frames = 1;
  EXPECT_THROW(renderDataset(o, "/proc/dsmloop_synth_cannot_write_here"), InputError);
  synth_test::TempDir dir("err");
  std::ofstream(dir.path / "file") << "x";
  EXPECT_THROW(renderDataset(o, (dir.path / "file").string()), InputError);
}

TEST(SynthDataset, TextureSourceIsReported) {
  SynthOptions o = synth_test::fastOptions();
  o.scene.photo_dir = "/nonexistent/visp";
  const Synthesizer without(o);
  EXPECT_EQ(without.scene().texture_source, "procedural");
  EXPECT_GT(cv::countNonZero(without.renderFrame(0).image > 20), 752 * 480 / 2);
  const std::string visp = "/usr/share/visp-images-data/ViSP-images";
  if (!fs::is_directory(visp)) GTEST_SKIP() << "visp-images-data not installed: " << visp;
  o.scene.photo_dir = visp;
  const Synthesizer with(o);
  EXPECT_NE(with.scene().texture_source.find("photos"), std::string::npos);
  EXPECT_GT(cv::norm(with.renderFrame(0).image, without.renderFrame(0).image, cv::NORM_L1), 0.0);
}
