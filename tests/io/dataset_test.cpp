#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <zlib.h>

#include <cmath>

#include "dsmloop/io/dataset.h"
#include "dsmloop/io/photometric.h"
#include "dsmloop/io/zip_reader.h"
#include "dsmloop/util/error.h"
#include "io_test_util.h"

using namespace dsmloop;
using namespace dsmloop::test;

namespace {
/// Runs f, expects an InputError whose one-line message contains every one of `parts`.
template <class F>
void expectInputError(F&& f, std::initializer_list<std::string> parts) {
  try {
    f();
    ADD_FAILURE() << "no InputError thrown";
  } catch (const InputError& e) {
    const std::string m = e.what();
    for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << "'" << p << "' not in: " << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << "not one line: " << m;
  }
}

double meanOf(const cv::Mat& m) { return cv::mean(m)[0]; }
}  // namespace

// ---------------------------------------------------------------------------------------------
// EuRoC

TEST(EurocReader, ReadsFramesCalibrationAndLazyImages) {
  TempDir d("euroc");
  makeEuroc(d.path(), 5);
  auto ds = openDataset(d.path().string());
  EXPECT_EQ(ds->format(), "euroc");
  ASSERT_EQ(ds->size(), 5u);
  EXPECT_EQ(ds->timestampNs(0), 1000000000LL);
  EXPECT_EQ(ds->timestampNs(4), 1200000000LL);
  EXPECT_EQ(ds->frameName(2), "1100000000.png");
  EXPECT_EQ(ds->calibration().width, 32);
  EXPECT_DOUBLE_EQ(ds->calibration().fy, 41.0);
  EXPECT_FALSE(ds->groundTruth().has_value());
  const cv::Mat img = ds->loadImage(3);
  ASSERT_EQ(img.type(), CV_8UC1);
  EXPECT_EQ(cv::norm(img, testImage(32, 24, 30), cv::NORM_INF), 0.0);
  // Lazy: an image deleted after opening is only noticed when it is loaded.
  fs::remove(d.path() / "mav0/cam0/data/1050000000.png");
  expectInputError([&] { ds->loadImage(1); }, {"1050000000.png", "missing"});
  EXPECT_NO_THROW(ds->loadImage(0));
  // The mav0 folder itself works too.
  EXPECT_EQ(openDataset((d.path() / "mav0").string())->size(), 5u);
  expectInputError([&] { readDatasetGroundTruth(d.path().string()); }, {"no ground truth"});
  // --calib overrides sensor.yaml.
  writeFile(d.path() / "other.yaml", "resolution: [32, 24]\nintrinsics: [99, 98, 16, 12]\n");
  DatasetOptions o;
  o.calib = (d.path() / "other.yaml").string();
  EXPECT_DOUBLE_EQ(openDataset(d.path().string(), o)->calibration().fx, 99.0);
}

TEST(EurocReader, ReverseAndCuts) {
  TempDir d("cuts");
  makeEuroc(d.path(), 10);
  DatasetOptions o;
  o.reverse = true;
  auto ds = openDataset(d.path().string(), o);
  ASSERT_EQ(ds->size(), 10u);
  for (size_t i = 0; i < 10; ++i) EXPECT_EQ(ds->timestampNs(i), 1000000000LL + (9 - i) * 50000000LL);
  EXPECT_EQ(cv::norm(ds->loadImage(0), testImage(32, 24, 90), cv::NORM_INF), 0.0);
  EXPECT_EQ(ds->originalIndex(0), 9u);

  o = {};
  o.start = 2, o.end = 7;
  ds = openDataset(d.path().string(), o);
  ASSERT_EQ(ds->size(), 5u);
  EXPECT_EQ(ds->timestampNs(0), 1100000000LL);
  EXPECT_EQ(ds->timestampNs(4), 1300000000LL);

  o.reverse = true, o.max_frames = 2;  // cut [2,7), reverse, then the first 2 played
  ds = openDataset(d.path().string(), o);
  ASSERT_EQ(ds->size(), 2u);
  EXPECT_EQ(ds->originalIndex(0), 6u);
  EXPECT_EQ(ds->originalIndex(1), 5u);

  o = {};
  o.end = 100;  // past the end: clamped
  EXPECT_EQ(openDataset(d.path().string(), o)->size(), 10u);
  o = {};
  o.start = 10;
  expectInputError([&] { openDataset(d.path().string(), o); }, {"no frames selected"});
  o = {};
  o.start = 5, o.end = 3;
  expectInputError([&] { openDataset(d.path().string(), o); }, {"dataset.end"});
  o = {};
  o.max_frames = 0;
  expectInputError([&] { openDataset(d.path().string(), o); }, {"max_frames"});
}

TEST(EurocReader, GroundTruthIsCameraPoses) {
  TempDir d("gt");
  // T_BS: rotation of 90 degrees about z, translation (0.1, 0.2, 0.3).
  makeEuroc(d.path(), 3, 32, 24,
            "T_BS:\n  cols: 4\n  rows: 4\n  data: [0, -1, 0, 0.1, 1, 0, 0, 0.2, 0, 0, 1, 0.3, 0, 0, 0, 1]\n");
  writeFile(d.path() / "mav0/state_groundtruth_estimate0/data.csv",
            "#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z,v_x,v_y,v_z\n"
            "1000000000,1,2,3,1,0,0,0,0,0,0\n"
            "1050000000,1,2,4,0.7071067811865476,0.7071067811865476,0,0,0,0,0\n");
  auto ds = openDataset(d.path().string());
  auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  ASSERT_EQ(gt->size(), 2u);
  EXPECT_EQ(gt->t_ns[1], 1050000000LL);
  EXPECT_NE(ds->groundTruthSource().find("state_groundtruth_estimate0"), std::string::npos);
  // Independent computation: T_world_cam = T_world_body * T_body_cam with plain matrices.
  Eigen::Matrix4d T_bc;
  T_bc << 0, -1, 0, 0.1, 1, 0, 0, 0.2, 0, 0, 1, 0.3, 0, 0, 0, 1;
  Eigen::Matrix4d T_wb = Eigen::Matrix4d::Identity();
  T_wb.block<3, 3>(0, 0) = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T_wb.block<3, 1>(0, 3) = Eigen::Vector3d(1, 2, 4);
  const Eigen::Matrix4d expected = T_wb * T_bc;
  EXPECT_LT((gt->T_world_cam[1].matrix() - expected).norm(), 1e-9);
  EXPECT_LT((gt->T_world_cam[0].translation() - Eigen::Vector3d(1.1, 2.2, 3.3)).norm(), 1e-12);
  // readDatasetGroundTruth gives the same.
  const Trajectory t2 = readDatasetGroundTruth(d.path().string());
  EXPECT_LT((t2.T_world_cam[1].matrix() - expected).norm(), 1e-9);
}

TEST(EurocReader, PrefersAslCsvOverTumGroundTruth) {
  TempDir d("gtpref");
  makeEuroc(d.path(), 3);
  writeFile(d.path() / "groundtruth_tum.txt", "1.0 9 9 9 0 0 0 1\n1.05 9 9 9 0 0 0 1\n");
  auto ds = openDataset(d.path().string());
  ASSERT_TRUE(ds->groundTruth().has_value());
  EXPECT_NE(ds->groundTruthSource().find("groundtruth_tum.txt"), std::string::npos);  // only one there
  EXPECT_DOUBLE_EQ(ds->groundTruth()->T_world_cam[0].translation().x(), 9.0);
  writeFile(d.path() / "mav0/state_groundtruth_estimate0/data.csv", "#t\n1000000000,1,2,3,1,0,0,0\n");
  ds = openDataset(d.path().string());
  EXPECT_NE(ds->groundTruthSource().find("data.csv"), std::string::npos);
  EXPECT_DOUBLE_EQ(ds->groundTruth()->T_world_cam[0].translation().x(), 1.0);
  expectInputError([&] { readDatasetGroundTruth(d.path().string(), 1); }, {"cam1"});
}

TEST(EurocReader, BadInputsNameTheFile) {
  TempDir d("bad");
  // Missing folder.
  expectInputError([&] { openDataset((d.path() / "nope").string()); }, {"nope", "no such file"});
  // Unknown layout.
  writeFile(d.path() / "empty/readme.txt", "hello");
  expectInputError([&] { openDataset((d.path() / "empty").string()); }, {"empty", "unknown dataset layout"});
  // Unknown format name.
  DatasetOptions o;
  o.format = "bogus";
  expectInputError([&] { openDataset((d.path() / "empty").string(), o); }, {"bogus"});
  // Forced format that does not fit.
  o.format = "kitti";
  const fs::path e1 = d.path() / "e1";
  makeEuroc(e1, 3);
  EXPECT_THROW(openDataset(e1.string(), o), InputError);
  // Missing camera 1.
  o = {};
  o.camera = 1;
  expectInputError([&] { openDataset(e1.string(), o); }, {"cam1"});
  // Missing image folder.
  fs::rename(e1 / "mav0/cam0/data", e1 / "mav0/cam0/data_away");
  expectInputError([&] { openDataset(e1.string()); }, {"data", "image folder is missing"});
  fs::rename(e1 / "mav0/cam0/data_away", e1 / "mav0/cam0/data");
  // Missing sensor.yaml.
  fs::remove(e1 / "mav0/cam0/sensor.yaml");
  expectInputError([&] { openDataset(e1.string()); }, {"sensor.yaml", "missing"});
  // NaN in the calibration.
  writeFile(e1 / "mav0/cam0/sensor.yaml", "resolution: [32, 24]\nintrinsics: [.nan, 40, 16, 12]\n");
  expectInputError([&] { openDataset(e1.string()); }, {"sensor.yaml", "intrinsics"});
  // Missing field.
  writeFile(e1 / "mav0/cam0/sensor.yaml", "intrinsics: [40, 40, 16, 12]\n");
  expectInputError([&] { openDataset(e1.string()); }, {"sensor.yaml", "resolution"});
  writeFile(e1 / "mav0/cam0/sensor.yaml", pinholeYaml(32, 24));
  ASSERT_NO_THROW(openDataset(e1.string()));

  // Timestamps: empty, duplicated, backwards, not a number.
  const fs::path csv = e1 / "mav0/cam0/data.csv";
  writeFile(csv, "#timestamp [ns],filename\n");
  expectInputError([&] { openDataset(e1.string()); }, {"data.csv", "no frames"});
  writeFile(csv, "1000000000,1000000000.png\n1000000000,1050000000.png\n");
  expectInputError([&] { openDataset(e1.string()); }, {"data.csv", "duplicated"});
  writeFile(csv, "1050000000,1050000000.png\n1000000000,1000000000.png\n");
  expectInputError([&] { openDataset(e1.string()); }, {"data.csv", "backwards"});
  writeFile(csv, "10x0,1000000000.png\n");
  expectInputError([&] { openDataset(e1.string()); }, {"data.csv", "line 1", "bad timestamp"});
  writeFile(csv, "1000000000\n");
  expectInputError([&] { openDataset(e1.string()); }, {"data.csv", "line 1"});

  // Corrupt and wrong-size images are reported by name when loaded.
  writeFile(csv, "1000000000,1000000000.png\n1050000000,1050000000.png\n1100000000,1100000000.png\n");
  writeFile(e1 / "mav0/cam0/data/1050000000.png", "this is not a png");
  writeImage(e1 / "mav0/cam0/data/1100000000.png", testImage(16, 16, 0));
  auto ds = openDataset(e1.string());
  EXPECT_NO_THROW(ds->loadImage(0));
  expectInputError([&] { ds->loadImage(1); }, {"1050000000.png", "corrupt"});
  expectInputError([&] { ds->loadImage(2); }, {"1100000000.png", "16x16"});
  // A truncated PNG (valid header, data cut off).
  {
    std::vector<uint8_t> buf;
    cv::imencode(".png", testImage(32, 24, 5), buf);
    buf.resize(buf.size() / 2);
    writeFile(e1 / "mav0/cam0/data/1050000000.png", std::string(buf.begin(), buf.end()));
    expectInputError([&] { ds->loadImage(1); }, {"1050000000.png"});
  }
  // A truncated JPEG (libjpeg alone would only warn and fill in grey).
  {
    std::vector<uint8_t> buf;
    cv::imencode(".jpg", testImage(32, 24, 5), buf);
    writeFile(e1 / "mav0/cam0/data/a.jpg", std::string(buf.begin(), buf.end()));
    buf.resize(buf.size() * 2 / 3);
    writeFile(e1 / "mav0/cam0/data/b.jpg", std::string(buf.begin(), buf.end()));
    writeFile(e1 / "mav0/cam0/data/c.jpg", "");
    writeFile(csv, "1000000000,a.jpg\n1050000000,b.jpg\n1100000000,c.jpg\n");
    ds = openDataset(e1.string());
    EXPECT_NEAR(meanOf(ds->loadImage(0)), meanOf(testImage(32, 24, 5)), 3.0);
    expectInputError([&] { ds->loadImage(1); }, {"b.jpg", "truncated"});
    expectInputError([&] { ds->loadImage(2); }, {"c.jpg", "empty"});
  }
}

// ---------------------------------------------------------------------------------------------
// KITTI

namespace {
void makeKitti(const fs::path& root, int n, bool right = false) {
  std::string times;
  for (int i = 0; i < n; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.png", i);
    writeImage(root / "image_0" / name, testImage(40, 20, 5 * i));
    if (right) writeImage(root / "image_1" / name, testImage(40, 20, 5 * i + 1));
    char t[32];
    std::snprintf(t, sizeof t, "%e\n", i * 0.1037);
    times += t;
  }
  writeFile(root / "times.txt", times);
  writeFile(root / "calib.txt",
            "P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 "
            "7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 "
            "1.000000000000e+00 0.000000000000e+00\n"
            "P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 "
            "7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 "
            "1.000000000000e+00 0.000000000000e+00\n");
}
}  // namespace

TEST(KittiReader, CalibTimesAndGroundTruth) {
  TempDir d("kitti");
  const fs::path seq = d.path() / "sequences" / "07";
  makeKitti(seq, 4, true);
  auto ds = openDataset(seq.string());
  EXPECT_EQ(ds->format(), "kitti");
  ASSERT_EQ(ds->size(), 4u);
  EXPECT_DOUBLE_EQ(ds->calibration().fx, 718.856);
  EXPECT_DOUBLE_EQ(ds->calibration().cy, 185.2157);
  EXPECT_EQ(ds->calibration().width, 40);
  EXPECT_EQ(ds->calibration().model, DistortionModel::None);
  EXPECT_EQ(ds->timestampNs(1), 103700000LL);
  EXPECT_EQ(ds->timestampNs(3), 311100000LL);
  EXPECT_FALSE(ds->groundTruth().has_value());
  // Ground truth in ../../poses/07.txt, one pose per frame: frame times attached.
  std::string poses;
  for (int i = 0; i < 4; ++i) poses += "1 0 0 " + std::to_string(i) + " 0 1 0 0 0 0 1 " + std::to_string(2 * i) + "\n";
  writeFile(d.path() / "poses" / "07.txt", poses);
  ds = openDataset(seq.string());
  auto gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  ASSERT_EQ(gt->size(), 4u);
  EXPECT_FALSE(gt->by_index);
  EXPECT_EQ(gt->t_ns[2], 207400000LL);
  EXPECT_DOUBLE_EQ(gt->T_world_cam[3].translation().z(), 6.0);
  // The right camera: 386.1448 / 718.856 = 0.5371 m to the right of the left one.
  DatasetOptions o;
  o.camera = 1;
  ds = openDataset(seq.string(), o);
  EXPECT_EQ(cv::norm(ds->loadImage(0), testImage(40, 20, 1), cv::NORM_INF), 0.0);
  gt = ds->groundTruth();
  ASSERT_TRUE(gt.has_value());
  EXPECT_NEAR(gt->T_world_cam[1].translation().x(), 1.0 + 386.1448 / 718.856, 1e-12);
  // poses.txt beside the images is preferred.
  writeFile(seq / "poses.txt", "1 0 0 5 0 1 0 0 0 0 1 0\n");
  EXPECT_EQ(openDataset(seq.string())->groundTruth()->size(), 1u);
}

TEST(KittiReader, BadInputs) {
  TempDir d("kittibad");
  makeKitti(d.path(), 3);
  DatasetOptions o;
  o.camera = 1;
  expectInputError([&] { openDataset(d.path().string(), o); }, {"image_1"});
  writeFile(d.path() / "times.txt", "0.0\n0.1\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "2 timestamps but 3 images"});
  writeFile(d.path() / "times.txt", "0.0\n0.1\n0.1\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "duplicated"});
  writeFile(d.path() / "times.txt", "0.0\nabc\n0.2\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "line 2"});
  writeFile(d.path() / "times.txt", "0.0\n0.1\n0.2\n");
  writeFile(d.path() / "calib.txt", "P0: 1 2 3\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"calib.txt", "12 numbers"});
  writeFile(d.path() / "calib.txt", "P1: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"calib.txt", "P0"});
  writeFile(d.path() / "calib.txt", "P0: nan 0 0 0 0 1 0 0 0 0 1 0\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"calib.txt"});
  // A corrupt first image: the size comes from the next one, the frame itself fails on loading.
  makeKitti(d.path(), 3);
  writeFile(d.path() / "image_0/000000.png", "broken");
  auto ds = openDataset(d.path().string());
  EXPECT_EQ(ds->calibration().width, 40);
  expectInputError([&] { ds->loadImage(0); }, {"000000.png", "corrupt"});
  EXPECT_NO_THROW(ds->loadImage(1));
}

// ---------------------------------------------------------------------------------------------
// TUM RGB-D

TEST(TumRgbdReader, ColourToGreyAndGroundTruth) {
  TempDir d("rgbd");
  const fs::path root = d.path() / "rgbd_dataset_custom";
  std::string rgb = "# color images\n# file: 'x.bag'\n# timestamp filename\n";
  std::vector<cv::Mat> colour;
  for (int i = 0; i < 3; ++i) {
    cv::Mat c(24, 32, CV_8UC3);
    for (int y = 0; y < 24; ++y)
      for (int x = 0; x < 32; ++x) c.at<cv::Vec3b>(y, x) = cv::Vec3b(10 * i + x, 3 * y, 200 - x);
    colour.push_back(c);
    const std::string name = "rgb/1305031102." + std::to_string(175304 + 33 * i) + ".png";
    writeImage(root / name, c);
    rgb += "1305031102." + std::to_string(175304 + 33 * i) + " " + name + "\n";
  }
  writeFile(root / "rgb.txt", rgb);
  expectInputError([&] { openDataset(root.string()); }, {"calibration", "--calib"});
  writeFile(root / "calib.yaml", pinholeYaml(32, 24));
  writeFile(root / "groundtruth.txt", "# gt\n1305031102.1 1 2 3 0 0 0 1\n1305031102.2 1 2 3.5 0 0 0 1\n");
  auto ds = openDataset(root.string());
  EXPECT_EQ(ds->format(), "tumrgbd");
  ASSERT_EQ(ds->size(), 3u);
  EXPECT_EQ(ds->timestampNs(1), 1305031102175337000LL);
  cv::Mat grey;
  cv::cvtColor(colour[2], grey, cv::COLOR_BGR2GRAY);
  EXPECT_LE(cv::norm(ds->loadImage(2), grey, cv::NORM_INF), 1.0);
  ASSERT_TRUE(ds->groundTruth().has_value());
  EXPECT_EQ(ds->groundTruth()->size(), 2u);
  // Built-in Freiburg intrinsics when the folder name says which camera.
  const fs::path fr1 = d.path() / "rgbd_dataset_freiburg1_xyz";
  fs::create_directories(fr1);
  writeFile(fr1 / "rgb.txt", "1.0 rgb/a.png\n");
  ds = openDataset(fr1.string());
  EXPECT_DOUBLE_EQ(ds->calibration().fx, 517.3);
  EXPECT_EQ(ds->calibration().distortion.size(), 5u);
  expectInputError([&] { ds->loadImage(0); }, {"a.png", "missing"});
}

// ---------------------------------------------------------------------------------------------
// TUM monoVO

namespace {
void makeTumVo(const fs::path& root, int n, int w = 32, int h = 24) {
  std::string times;
  for (int i = 0; i < n; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%05d.png", i);
    writeImage(root / "images" / name, testImage(w, h, 20 * i));
    char line[64];
    std::snprintf(line, sizeof line, "%05d %.6f %.4f\n", i, 1.5 + i * 0.05, 10.0 + i);
    times += line;
  }
  writeFile(root / "times.txt", times);
  // FOV model in DSO's relative format.
  writeFile(root / "camera.txt", "0.535719 0.669567 0.493249 0.500409 0.897966\n" + std::to_string(w) + " " +
                                     std::to_string(h) + "\ncrop\n" + std::to_string(w) + " " + std::to_string(h) + "\n");
}

// A .zip writer for the test (stored or raw-deflate entries), so the reader is checked against
// archives built from the format description, not by itself.
std::string zipArchive(const std::vector<std::pair<std::string, std::string>>& files, bool compress) {
  std::string out, cd;
  auto u16 = [](std::string& s, uint16_t v) { s += char(v & 0xff), s += char(v >> 8); };
  auto u32 = [](std::string& s, uint32_t v) {
    for (int k = 0; k < 4; ++k) s += char((v >> (8 * k)) & 0xff);
  };
  for (const auto& [name, data] : files) {
    const uint32_t crc = crc32(0, reinterpret_cast<const Bytef*>(data.data()), data.size());
    std::string comp = data;
    if (compress) {
      z_stream zs{};
      deflateInit2(&zs, 6, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
      comp.resize(deflateBound(&zs, data.size()));
      zs.next_in = (Bytef*)data.data();
      zs.avail_in = data.size();
      zs.next_out = (Bytef*)comp.data();
      zs.avail_out = comp.size();
      ::deflate(&zs, Z_FINISH);
      comp.resize(zs.total_out);
      deflateEnd(&zs);
    }
    const uint32_t offset = out.size();
    u32(out, 0x04034b50), u16(out, 20), u16(out, 0), u16(out, compress ? 8 : 0), u16(out, 0), u16(out, 0);
    u32(out, crc), u32(out, comp.size()), u32(out, data.size()), u16(out, name.size()), u16(out, 0);
    out += name + comp;
    u32(cd, 0x02014b50), u16(cd, 20), u16(cd, 20), u16(cd, 0), u16(cd, compress ? 8 : 0), u16(cd, 0), u16(cd, 0);
    u32(cd, crc), u32(cd, comp.size()), u32(cd, data.size()), u16(cd, name.size()), u16(cd, 0), u16(cd, 0);
    u16(cd, 0), u16(cd, 0), u32(cd, 0), u32(cd, offset);
    cd += name;
  }
  const uint32_t cd_offset = out.size();
  out += cd;
  u32(out, 0x06054b50), u16(out, 0), u16(out, 0), u16(out, files.size()), u16(out, files.size());
  u32(out, cd.size()), u32(out, cd_offset), u16(out, 0);
  return out;
}
}  // namespace

TEST(TumVoReader, TimesExposureCameraAndPhotometric) {
  TempDir d("tumvo");
  makeTumVo(d.path(), 4);
  auto ds = openDataset(d.path().string());
  EXPECT_EQ(ds->format(), "tumvo");
  ASSERT_EQ(ds->size(), 4u);
  EXPECT_EQ(ds->timestampNs(2), 1600000000LL);
  ASSERT_TRUE(ds->exposureMs(3).has_value());
  EXPECT_DOUBLE_EQ(*ds->exposureMs(3), 13.0);
  EXPECT_EQ(ds->calibration().model, DistortionModel::Fov);
  EXPECT_NEAR(ds->calibration().fx, 0.535719 * 32, 1e-12);
  EXPECT_NEAR(ds->calibration().cx, 0.493249 * 32 - 0.5, 1e-12);
  EXPECT_TRUE(ds->photometric().empty());
  EXPECT_EQ(cv::norm(ds->loadImage(1), testImage(32, 24, 20), cv::NORM_INF), 0.0);

  // Photometric calibration: G^-1(I) = I^2 / 255 (rescaled to [0, 255]), 16-bit vignette.
  std::string pcalib;
  for (int i = 0; i < 256; ++i) pcalib += std::to_string(i * i / 255.0 * 3.0 + 7.0) + " ";
  writeFile(d.path() / "pcalib.txt", pcalib + "\n");
  cv::Mat vig(24, 32, CV_16U);
  for (int y = 0; y < 24; ++y)
    for (int x = 0; x < 32; ++x) vig.at<uint16_t>(y, x) = static_cast<uint16_t>(60000 - 1000 * std::abs(x - 16));
  writeImage(d.path() / "vignette.png", vig);
  ds = openDataset(d.path().string());
  const PhotometricCalibration& pc = ds->photometric();
  ASSERT_FALSE(pc.empty());
  ASSERT_EQ(pc.inverse_response.size(), 256u);
  EXPECT_NEAR(pc.inverse_response[0], 0.0f, 1e-4);
  EXPECT_NEAR(pc.inverse_response[255], 255.0f, 1e-3);
  EXPECT_NEAR(pc.inverse_response[100], 100.0 * 100.0 / 255.0, 1e-3);
  ASSERT_EQ(pc.vignette.type(), CV_32F);
  EXPECT_NEAR(pc.vignette.at<float>(0, 16), 1.0f, 1e-6);
  EXPECT_NEAR(pc.vignette.at<float>(0, 0), 44000.0f / 60000.0f, 1e-6);
  const cv::Mat raw = ds->loadImage(0);
  const cv::Mat irr = applyPhotometric(pc, raw);
  ASSERT_EQ(irr.type(), CV_32F);
  const int I = raw.at<uint8_t>(5, 3);
  EXPECT_NEAR(irr.at<float>(5, 3), (I * I / 255.0) / ((60000.0 - 13000.0) / 60000.0), 1e-3);

  // Bad photometric files.
  writeFile(d.path() / "pcalib.txt", "1 2 3\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"pcalib.txt", "256"});
  std::string decreasing;
  for (int i = 0; i < 256; ++i) decreasing += std::to_string(255 - i) + " ";
  writeFile(d.path() / "pcalib.txt", decreasing);
  expectInputError([&] { openDataset(d.path().string()); }, {"pcalib.txt", "increase"});
  fs::remove(d.path() / "pcalib.txt");
  writeImage(d.path() / "vignette.png", cv::Mat(10, 10, CV_8U, cv::Scalar(255)));
  expectInputError([&] { openDataset(d.path().string()); }, {"vignette.png", "10x10"});
  fs::remove(d.path() / "vignette.png");

  // times.txt problems.
  writeFile(d.path() / "times.txt", "00000 1.5 10\n00001 1.55 10\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "2 timestamps but 4 images"});
  writeFile(d.path() / "times.txt", "00000 1.5 10\n00001 1.4 10\n00002 1.6 1\n00003 1.7 1\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "backwards"});
  writeFile(d.path() / "times.txt", "00000 1.5 10\n00001 1.55 -3\n00002 1.6 1\n00003 1.7 1\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"times.txt", "exposure"});
  writeFile(d.path() / "camera.txt", "1 2\n");
  writeFile(d.path() / "times.txt", "00000 1.5 10\n00001 1.55 10\n00002 1.6 1\n00003 1.7 1\n");
  expectInputError([&] { openDataset(d.path().string()); }, {"camera.txt"});
}

TEST(TumVoReader, ImagesZip) {
  for (bool compress : {false, true}) {
    TempDir d("tumvozip");
    makeTumVo(d.path(), 3);
    std::vector<std::pair<std::string, std::string>> files;
    for (int i = 0; i < 3; ++i) {
      char name[32];
      std::snprintf(name, sizeof name, "%05d.png", i);
      std::vector<uint8_t> buf;
      cv::imencode(".png", testImage(32, 24, 40 + i), buf);
      files.push_back({name, std::string(buf.begin(), buf.end())});
    }
    files.push_back({"readme.txt", "not an image"});
    writeFile(d.path() / "images.zip", zipArchive(files, compress));
    fs::remove_all(d.path() / "images");
    auto ds = openDataset(d.path().string());
    ASSERT_EQ(ds->size(), 3u);
    EXPECT_EQ(ds->frameName(2), "00002.png");
    EXPECT_EQ(cv::norm(ds->loadImage(2), testImage(32, 24, 42), cv::NORM_INF), 0.0) << "deflate " << compress;
  }
  TempDir d("badzip");
  writeFile(d.path() / "x.zip", "PK garbage that is not a zip archive at all......");
  expectInputError([&] { ZipReader z((d.path() / "x.zip").string()); }, {"x.zip", "zip"});
  // A corrupted entry is caught by its CRC.
  std::string z = zipArchive({{"a.png", std::string(100, 'x')}}, false);
  z[40] ^= 1;
  writeFile(d.path() / "y.zip", z);
  ZipReader zr((d.path() / "y.zip").string());
  ASSERT_EQ(zr.names().size(), 1u);
  expectInputError([&] { zr.read("a.png"); }, {"y.zip:a.png", "CRC"});
  expectInputError([&] { zr.read("b.png"); }, {"b.png", "no such entry"});
}

// Found by fuzzing (fuzz/corpus/zip/regression-*): the sizes of an entry come from the archive and
// were allocated before anything was read, so ~100 bytes could ask for 2-4 GB.
TEST(TumVoReader, ZipEntrySizesAreCheckedBeforeAllocating) {
  TempDir d("zipsizes");
  auto patched = [](bool compress, uint32_t compressed, uint32_t uncompressed) {
    std::string z = zipArchive({{"a.png", std::string(100, 'x')}}, compress);
    const size_t cd = z.find("PK\x01\x02");
    for (int k = 0; k < 4; ++k) {
      z[cd + 20 + k] = char((compressed >> (8 * k)) & 0xff);
      z[cd + 24 + k] = char((uncompressed >> (8 * k)) & 0xff);
    }
    return z;
  };
  writeFile(d.path() / "big.zip", patched(false, 0xfffffff0u, 0xfffffff0u));
  expectInputError([&] { ZipReader((d.path() / "big.zip").string()).read("a.png"); }, {"big.zip:a.png", "truncated"});
  const std::string small = zipArchive({{"a.png", std::string(100, 'x')}}, true);
  const uint32_t comp = static_cast<uint32_t>(small.size() - 2 * 5 - 30 - 46 - 22);  // payload bytes of the one entry
  writeFile(d.path() / "bomb.zip", patched(true, comp, 0xfffffff0u));
  expectInputError([&] { ZipReader((d.path() / "bomb.zip").string()).read("a.png"); }, {"bomb.zip:a.png", "too large"});
}

// Found by fuzzing (fuzz/corpus/image/regression-hdr-colour, regression-exr-huge-attribute): OpenCV
// decodes whatever format the bytes' signature names, whatever the file's name: a Radiance HDR came
// back in colour (a frame of the wrong type), an OpenEXR header of 547 bytes asked for 1.9 GB.
// Frames are decoded from PNG, JPEG, PNM, BMP and TIFF only, always as 8-bit grey.
TEST(DecodeGreyImage, EveryDecodedImageIsEightBitGreyOfASupportedFormat) {
  auto encode = [](const std::string& ext, const cv::Mat& m) {
    std::vector<uint8_t> b;
    EXPECT_TRUE(cv::imencode(ext, m, b)) << ext;
    return b;
  };
  const cv::Mat colour(12, 16, CV_8UC3, cv::Scalar(10, 20, 30)), grey(12, 16, CV_8UC1, cv::Scalar(40));
  for (const char* ext : {".png", ".jpg", ".pgm", ".ppm", ".bmp", ".tiff"}) {
    const cv::Mat& m = std::string(ext) == ".pgm" ? grey : colour;  // PGM is grey only
    const cv::Mat g = decodeGreyImage(encode(ext, m), std::string("c") + ext, 16, 12);
    EXPECT_EQ(g.type(), CV_8UC1) << ext;
    EXPECT_EQ(g.size(), cv::Size(16, 12)) << ext;
  }
  const cv::Mat deep(12, 16, CV_16U, cv::Scalar(100 * 256 + 7));
  const cv::Mat d = decodeGreyImage(encode(".png", deep), "deep.png", 0, 0);  // 0 x 0: any size
  ASSERT_EQ(d.type(), CV_8UC1);
  EXPECT_EQ(d.at<uint8_t>(3, 4), 100);
  expectInputError([&] { decodeGreyImage(encode(".png", colour), "c.png", 15, 12); }, {"c.png", "16x12"});
  const cv::Mat hdr(12, 16, CV_32FC3, cv::Scalar(0.2, 0.5, 0.8));
  expectInputError([&] { decodeGreyImage(encode(".hdr", hdr), "a.png", 16, 12); }, {"a.png", "supported format"});
  const std::vector<uint8_t> exr = {0x76, 0x2f, 0x31, 0x01, 0x02, 0, 0, 0, 'c', 'h', 'a', 'n', 'n', 'e', 'l', 's', 0};
  expectInputError([&] { decodeGreyImage(exr, "b.png", 16, 12); }, {"b.png", "supported format"});
}

// ---------------------------------------------------------------------------------------------
// Folder and video

TEST(FolderReader, SortedImagesCalibAndFps) {
  TempDir d("folder");
  for (int i : {2, 0, 1}) writeImage(d.path() / ("img_" + std::to_string(i) + ".jpg"), testImage(32, 24, 50 * i));
  expectInputError([&] { openDataset(d.path().string()); }, {"--calib"});
  writeFile(d.path() / "my.yaml", pinholeYaml(32, 24));
  DatasetOptions o;
  o.calib = (d.path() / "my.yaml").string();
  auto ds = openDataset(d.path().string(), o);
  EXPECT_EQ(ds->format(), "folder");
  ASSERT_EQ(ds->size(), 3u);
  EXPECT_EQ(ds->frameName(0), "img_0.jpg");
  EXPECT_EQ(ds->frameName(2), "img_2.jpg");
  EXPECT_EQ(ds->timestampNs(1), 50000000LL);  // default 20 Hz
  EXPECT_NEAR(meanOf(ds->loadImage(2)), meanOf(testImage(32, 24, 100)), 3.0);  // jpg is lossy
  o.fps = 10;
  ds = openDataset(d.path().string(), o);
  EXPECT_EQ(ds->timestampNs(2), 200000000LL);
  // calib.yaml beside the images is found on its own.
  writeFile(d.path() / "calib.yaml", pinholeYaml(32, 24));
  EXPECT_EQ(openDataset(d.path().string())->size(), 3u);
  o = {};
  o.calib = (d.path() / "none.yaml").string();
  expectInputError([&] { openDataset(d.path().string(), o); }, {"none.yaml"});
}

TEST(VideoReader, FramesInOrderAndReversed) {
  TempDir d("video");
  const fs::path file = d.path() / "clip.avi";
  {
    cv::VideoWriter w(file.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(64, 48), true);
    if (!w.isOpened()) GTEST_SKIP() << "OpenCV cannot write MJPG video here";
    for (int i = 0; i < 6; ++i) {
      cv::Mat f(48, 64, CV_8UC3, cv::Scalar(30 * i + 20, 30 * i + 20, 30 * i + 20));
      w.write(f);
    }
  }
  expectInputError([&] { openDataset(file.string()); }, {"clip.avi", "--calib"});
  writeFile(d.path() / "clip.yaml", pinholeYaml(64, 48));
  auto ds = openDataset(file.string());
  EXPECT_EQ(ds->format(), "video");
  ASSERT_EQ(ds->size(), 6u);
  EXPECT_EQ(ds->timestampNs(1), 40000000LL);  // 25 fps from the container
  for (size_t i = 0; i < 6; ++i) EXPECT_NEAR(meanOf(ds->loadImage(i)), 30.0 * i + 20, 3.0) << i;
  DatasetOptions o;
  o.reverse = true;
  o.fps = 10;
  ds = openDataset(file.string(), o);
  EXPECT_EQ(ds->timestampNs(0), 500000000LL);
  EXPECT_NEAR(meanOf(ds->loadImage(0)), 170.0, 3.0);
  EXPECT_NEAR(meanOf(ds->loadImage(5)), 20.0, 3.0);
  // A longer video played backwards (through the backward cache), and a cut of it.
  const fs::path longer = d.path() / "long.avi";
  {
    cv::VideoWriter w(longer.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 20.0, cv::Size(64, 48), true);
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 75; ++i) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar::all(3 * i + 10)));
  }
  writeFile(d.path() / "long.yaml", pinholeYaml(64, 48));
  o = {};
  o.reverse = true;
  ds = openDataset(longer.string(), o);
  ASSERT_EQ(ds->size(), 75u);
  for (size_t i = 0; i < 75; ++i) EXPECT_NEAR(meanOf(ds->loadImage(i)), 3.0 * (74 - i) + 10, 3.0) << i;
  EXPECT_NEAR(meanOf(ds->loadImage(3)), 3.0 * 71 + 10, 3.0);  // random access still right
  o.start = 10, o.end = 50, o.reverse = false;
  ds = openDataset(longer.string(), o);
  EXPECT_NEAR(meanOf(ds->loadImage(0)), 3.0 * 10 + 10, 3.0);
  EXPECT_EQ(ds->frameName(0), "frame 10");
  // Not a video.
  writeFile(d.path() / "bad.mp4", "garbage");
  writeFile(d.path() / "bad.yaml", pinholeYaml(64, 48));
  EXPECT_THROW(openDataset((d.path() / "bad.mp4").string()), InputError);
  writeFile(d.path() / "notes.txt", "x");
  expectInputError([&] { openDataset((d.path() / "notes.txt").string()); }, {"notes.txt", "not a video"});
}

TEST(DatasetTimestamps, ParsesSecondsExactly) {
  // Through a TUM RGB-D rgb.txt: 9 fraction digits are kept exactly.
  TempDir d("secs");
  writeFile(d.path() / "calib.yaml", pinholeYaml(32, 24));
  writeFile(d.path() / "rgb.txt", "1403715273.262142976 a.png\n1403715273.312143104 b.png\n");
  auto ds = openDataset(d.path().string());
  EXPECT_EQ(ds->timestampNs(0), 1403715273262142976LL);
  EXPECT_EQ(ds->timestampNs(1), 1403715273312143104LL);
}
