#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "dsmloop/io/camera.h"
#include "dsmloop/util/error.h"

using namespace dsmloop;
namespace fs = std::filesystem;

namespace {
CameraCalibration eurocCam() {
  CameraCalibration c;
  c.width = 752, c.height = 480;
  c.fx = 458.654, c.fy = 457.296, c.cx = 367.215, c.cy = 248.375;
  c.model = DistortionModel::RadTan;
  c.distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
  c.source = "test-euroc";
  return c;
}
CameraCalibration fisheyeCam() {
  CameraCalibration c;
  c.width = 512, c.height = 512;
  c.fx = 190.97, c.fy = 190.97, c.cx = 254.93, c.cy = 256.89;
  c.model = DistortionModel::Equidistant;
  c.distortion = {0.0034823894, 0.000715034, -0.0020532361, 0.000202937};
  c.source = "test-fisheye";
  return c;
}
CameraCalibration fovCam() {
  CameraCalibration c;
  c.width = 640, c.height = 480;
  c.fx = 277.3, c.fy = 291.4, c.cx = 312.2, c.cy = 239.5;
  c.model = DistortionModel::Fov;
  c.distortion = {0.9259};
  c.source = "test-fov";
  return c;
}

fs::path tempDir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("dsmloop_camera_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void writeFile(const fs::path& p, const std::string& s) {
  std::ofstream f(p);
  f << s;
}

void expectRoundTrips(const CameraCalibration& c, double max_angle_deg) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u01(0, 1);
  const double tmax = std::tan(max_angle_deg * M_PI / 180);
  for (int k = 0; k < 2000; ++k) {
    // Ray -> pixel -> ray.
    const double r = tmax * std::sqrt(u01(rng)), phi = 2 * M_PI * u01(rng);
    const Vec3 ray(r * std::cos(phi), r * std::sin(phi), 1.0);
    const Vec2 uv = c.projectDistorted(ray * (1 + 3 * u01(rng)));
    const Vec3 back = c.unprojectDistorted(uv);
    EXPECT_NEAR(back.z(), 1.0, 0.0);
    EXPECT_NEAR((back - ray).norm(), 0.0, 1e-9 * (1 + r * r)) << toString(c.model) << " ray " << ray.transpose();
  }
  // Pixel -> ray -> pixel over the whole image.
  for (int v = 0; v < c.height; v += 7)
    for (int u = 0; u < c.width; u += 7) {
      const Vec2 uv(u, v);
      // A pinhole ray (z = 1) exists only below 90 degrees: skip fisheye pixels beyond ~80.
      if (c.model == DistortionModel::Equidistant && Vec2((u - c.cx) / c.fx, (v - c.cy) / c.fy).norm() > 1.4) continue;
      const Vec2 again = c.projectDistorted(c.unprojectDistorted(uv));
      EXPECT_NEAR((again - uv).norm(), 0.0, 1e-8) << toString(c.model) << " pixel " << u << "," << v;
    }
}
}  // namespace

TEST(Camera, ParseDistortionModelNames) {
  EXPECT_EQ(parseDistortionModel("radial-tangential"), DistortionModel::RadTan);
  EXPECT_EQ(parseDistortionModel("equidistant"), DistortionModel::Equidistant);
  EXPECT_EQ(parseDistortionModel("FOV"), DistortionModel::Fov);
  EXPECT_EQ(parseDistortionModel("none"), DistortionModel::None);
  EXPECT_THROW(parseDistortionModel("polynomial9"), InputError);
}

TEST(Camera, RadTanMatchesOpenCvProjectPoints) {
  const CameraCalibration c = eurocCam();
  cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
  cv::Mat D = (cv::Mat_<double>(1, 4) << c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3]);
  std::vector<cv::Point3d> pts = {{0.1, -0.2, 1.0}, {-0.5, 0.3, 1.5}, {0.6, 0.4, 1.0}, {0, 0, 2}};
  std::vector<cv::Point2d> proj;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, proj);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec2 uv = c.projectDistorted(Vec3(pts[i].x, pts[i].y, pts[i].z));
    EXPECT_NEAR(uv.x(), proj[i].x, 1e-9);
    EXPECT_NEAR(uv.y(), proj[i].y, 1e-9);
  }
}

TEST(Camera, RadTanWithK3MatchesOpenCv) {
  CameraCalibration c = eurocCam();
  c.distortion.push_back(0.01);
  cv::Mat K = (cv::Mat_<double>(3, 3) << c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
  cv::Mat D = (cv::Mat_<double>(1, 5) << c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3], 0.01);
  std::vector<cv::Point3d> pts = {{0.3, -0.25, 1.0}, {-0.5, 0.3, 1.2}};
  std::vector<cv::Point2d> proj;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, proj);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec2 uv = c.projectDistorted(Vec3(pts[i].x, pts[i].y, pts[i].z));
    EXPECT_NEAR(uv.x(), proj[i].x, 1e-9);
    EXPECT_NEAR(uv.y(), proj[i].y, 1e-9);
  }
}

TEST(Camera, EquidistantMatchesOpenCvFisheye) {
  const CameraCalibration c = fisheyeCam();
  cv::Matx33d K(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
  cv::Vec4d D(c.distortion[0], c.distortion[1], c.distortion[2], c.distortion[3]);
  std::vector<cv::Point3d> pts = {{0.1, -0.2, 1.0}, {-1.5, 0.8, 1.0}, {2.0, 2.0, 1.0}, {0.001, 0.0, 1.0}};
  std::vector<cv::Point2d> proj;
  cv::fisheye::projectPoints(pts, proj, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D);
  for (size_t i = 0; i < pts.size(); ++i) {
    const Vec2 uv = c.projectDistorted(Vec3(pts[i].x, pts[i].y, pts[i].z));
    EXPECT_NEAR(uv.x(), proj[i].x, 1e-7);
    EXPECT_NEAR(uv.y(), proj[i].y, 1e-7);
  }
}

TEST(Camera, FovMatchesClosedForm) {
  // w = pi/2: 2 tan(w/2) = 2, r_d = atan(2 r) / (pi/2). For r = 0.5: r_d = (pi/4)/(pi/2) = 0.5.
  CameraCalibration c;
  c.width = 100, c.height = 100, c.fx = 100, c.fy = 100, c.cx = 0, c.cy = 0;
  c.model = DistortionModel::Fov;
  c.distortion = {M_PI / 2};
  Vec2 uv = c.projectDistorted(Vec3(0.5, 0, 1));
  EXPECT_NEAR(uv.x(), 50.0, 1e-12);
  EXPECT_NEAR(uv.y(), 0.0, 1e-12);
  // r = sqrt(3)/2: atan(sqrt 3) = pi/3 -> r_d = 2/3.
  uv = c.projectDistorted(Vec3(0, std::sqrt(3.0) / 2, 1));
  EXPECT_NEAR(uv.y(), 100.0 * 2.0 / 3.0, 1e-12);
  // Near the centre the factor tends to 2 tan(w/2) / w = 4 / pi.
  uv = c.projectDistorted(Vec3(1e-14, 0, 1));
  EXPECT_NEAR(uv.x() / 1e-12, 4.0 / M_PI, 1e-9);
}

TEST(Camera, ProjectUnprojectAreInverses) {
  expectRoundTrips(eurocCam(), 40);
  expectRoundTrips(fisheyeCam(), 75);
  expectRoundTrips(fovCam(), 60);
  CameraCalibration none = eurocCam();
  none.model = DistortionModel::None;
  none.distortion.clear();
  expectRoundTrips(none, 40);
}

TEST(Camera, CheckRejectsBadCalibrations) {
  auto expectBad = [](CameraCalibration c, const std::string& what) {
    try {
      c.check();
      ADD_FAILURE() << "accepted: " << what;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(c.source), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  EXPECT_NO_THROW(eurocCam().check());
  CameraCalibration c = eurocCam();
  c.fx = std::nan("");
  expectBad(c, "finite");
  c = eurocCam();
  c.fy = -3;
  expectBad(c, "positive");
  c = eurocCam();
  c.width = 0;
  expectBad(c, "size");
  c = eurocCam();
  c.distortion = {0.1, 0.2, 0.3};
  expectBad(c, "4 or 5");
  c = fisheyeCam();
  c.distortion = {0.1};
  expectBad(c, "4 coefficients");
  c = fovCam();
  c.distortion = {};
  expectBad(c, "1 coefficient");
  c = fovCam();
  c.distortion = {4.0};
  expectBad(c, "(0, pi)");
  c = eurocCam();
  c.distortion[1] = std::numeric_limits<double>::infinity();
  expectBad(c, "not finite");
}

TEST(Camera, PinholeScaledKeepsPixelCentres) {
  PinholeCamera p;
  p.width = 752, p.height = 480, p.fx = 458.6, p.fy = 457.3, p.cx = 367.2, p.cy = 248.4;
  for (int level = 0; level < 4; ++level) {
    const PinholeCamera s = p.scaled(level);
    EXPECT_EQ(s.width, 752 >> level);
    EXPECT_EQ(s.height, 480 >> level);
    const double f = std::pow(2.0, level);
    EXPECT_DOUBLE_EQ(s.cx, (p.cx + 0.5) / f - 0.5);
    const Vec3 X(0.3, -0.2, 2.0);
    const Vec2 u0 = p.project(X), ul = s.project(X);
    // Pixel i of level l covers level-0 pixels [i 2^l, (i+1) 2^l): centre (i + 0.5) 2^l - 0.5.
    EXPECT_NEAR((ul.x() + 0.5) * f - 0.5, u0.x(), 1e-9);
    EXPECT_NEAR((ul.y() + 0.5) * f - 0.5, u0.y(), 1e-9);
  }
  const Eigen::Matrix3d K = p.K();
  EXPECT_EQ(K(0, 0), p.fx);
  EXPECT_EQ(K(1, 2), p.cy);
  EXPECT_EQ(K(2, 2), 1.0);
}

TEST(Undistorter, EurocKeepsSizeAndOnlyValidPixels) {
  const CameraCalibration c = eurocCam();
  Undistorter u(c);
  EXPECT_FALSE(u.isIdentity());
  EXPECT_EQ(u.output().width, 752);
  EXPECT_EQ(u.output().height, 480);
  // Crop: every output border pixel samples inside the input image.
  int checked = 0;
  for (int x = 0; x < 752; ++x)
    for (int y : {0, 479}) {
      const Vec2 s = u.sourcePixel(Vec2(x, y));
      EXPECT_TRUE(s.x() >= 0 && s.y() >= 0 && s.x() <= 751 && s.y() <= 479) << x << "," << y << " -> " << s.transpose();
      ++checked;
    }
  for (int y = 0; y < 480; ++y)
    for (int x : {0, 751}) {
      const Vec2 s = u.sourcePixel(Vec2(x, y));
      EXPECT_TRUE(s.x() >= 0 && s.y() >= 0 && s.x() <= 751 && s.y() <= 479) << x << "," << y;
    }
  EXPECT_GT(checked, 0);
  // The crop is tight: it keeps most of the field of view (barrel distortion: the output
  // focal length is within 25% of the input one).
  EXPECT_GT(u.output().fx, 0.75 * c.fx);
  EXPECT_LT(u.output().fx, 1.25 * c.fx);
  // alpha = 1 keeps everything: a wider view, so a smaller focal length.
  UndistortOptions full;
  full.alpha = 1;
  Undistorter uf(c, full);
  EXPECT_LT(uf.output().fx, u.output().fx);
  const Vec3 corner = c.unprojectDistorted(Vec2(0, 0));
  EXPECT_TRUE(uf.output().inImage(uf.output().project(corner), -1e-6));
}

TEST(Undistorter, ResamplesAKnownPattern) {
  // Render a smooth pattern as seen through the distorted camera, undistort it, and compare with
  // the pattern rendered directly in the output pinhole camera.
  for (const CameraCalibration& c : {eurocCam(), fisheyeCam(), fovCam()}) {
    auto pattern = [](const Vec3& ray) {
      // Smooth in angle, so that the fisheye periphery is not aliased.
      const double ax = std::atan2(ray.x(), ray.z()), ay = std::atan2(ray.y(), ray.z());
      return 128.0 + 90.0 * std::sin(5 * ax) * std::cos(4 * ay);
    };
    cv::Mat in(c.height, c.width, CV_32F);
    for (int v = 0; v < c.height; ++v)
      for (int u = 0; u < c.width; ++u) in.at<float>(v, u) = static_cast<float>(pattern(c.unprojectDistorted(Vec2(u, v))));
    Undistorter und(c);
    const cv::Mat out = und.undistort(in);
    ASSERT_EQ(out.type(), CV_32F);
    ASSERT_EQ(out.cols, und.output().width);
    double max_err = 0;
    for (int v = 2; v < out.rows - 2; v += 3)
      for (int u = 2; u < out.cols - 2; u += 3)
        max_err = std::max(max_err, std::abs(out.at<float>(v, u) - pattern(und.output().unproject(Vec2(u, v)))));
    EXPECT_LT(max_err, 1.0) << toString(c.model);
    // 8-bit input gives 8-bit output, the same as cv::remap with float maps built here.
    cv::Mat in8;
    in.convertTo(in8, CV_8U);
    const cv::Mat out8 = und.undistort(in8);
    EXPECT_EQ(out8.type(), CV_8U);
    cv::Mat mx(out.rows, out.cols, CV_32F), my(out.rows, out.cols, CV_32F);
    for (int v = 0; v < out.rows; ++v)
      for (int u = 0; u < out.cols; ++u) {
        const Vec2 s = c.projectDistorted(und.output().unproject(Vec2(u, v)));
        mx.at<float>(v, u) = static_cast<float>(s.x());
        my.at<float>(v, u) = static_cast<float>(s.y());
      }
    cv::Mat ref8, ref32;
    cv::remap(in8, ref8, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::remap(in, ref32, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    EXPECT_EQ(cv::norm(out8, ref8, cv::NORM_INF), 0.0) << toString(c.model);
    EXPECT_LT(cv::norm(out, ref32, cv::NORM_INF), 1e-3) << toString(c.model);
  }
}

TEST(Undistorter, IdentityWithoutDistortionAndOutputSize) {
  CameraCalibration c = eurocCam();
  c.model = DistortionModel::None;
  c.distortion.clear();
  Undistorter u(c);
  EXPECT_TRUE(u.isIdentity());
  EXPECT_EQ(u.output().fx, c.fx);
  EXPECT_EQ(u.output().cx, c.cx);
  cv::Mat img(480, 752, CV_8U, cv::Scalar(7));
  EXPECT_EQ(cv::norm(u.undistort(img), img, cv::NORM_INF), 0.0);
  EXPECT_THROW(u.undistort(cv::Mat(10, 10, CV_8U)), InputError);
  UndistortOptions half;
  half.out_width = 376, half.out_height = 240;
  Undistorter uh(eurocCam(), half);
  EXPECT_EQ(uh.output().width, 376);
  EXPECT_EQ(uh.undistort(cv::Mat(480, 752, CV_8U, cv::Scalar(1))).cols, 376);
  UndistortOptions bad;
  bad.alpha = 2;
  EXPECT_THROW(Undistorter(c, bad), InputError);
}

// Found by fuzzing (fuzz/corpus/calib_yaml/regression-folding-radtan, camera_txt/regression-width-1):
// a distortion without an inverse over the image (k1 = -1.25 folds the border back) or an image one
// pixel wide gave an output camera with a zero, negative or infinite focal length.
TEST(Undistorter, DegenerateOutputCameraIsAnInputError) {
  CameraCalibration c;
  c.width = 620, c.height = 481;
  c.fx = 572.5, c.fy = 423.0, c.cx = 319.2, c.cy = 238.7;
  c.model = DistortionModel::RadTan;
  c.distortion = {-1.25, 0.06, 0.0002, -0.0001};
  c.source = "folding.yaml";
  for (const double alpha : {0.0, 1.0})
    for (const int out_w : {0, 48}) {
      UndistortOptions o;
      o.alpha = alpha;
      if (out_w) o.out_width = out_w, o.out_height = 32;
      try {
        const Undistorter u(c, o);
        EXPECT_TRUE(std::isfinite(u.output().fx) && u.output().fx > 0 && std::isfinite(u.output().fy) &&
                    u.output().fy > 0)
            << "alpha " << alpha << " fx " << u.output().fx << " fy " << u.output().fy;
      } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("folding.yaml"), std::string::npos) << e.what();
      }
    }
  c = eurocCam();
  c.width = 1;
  try {
    Undistorter u(c, {});
    ADD_FAILURE() << "a 1-pixel-wide image was undistorted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("2x2"), std::string::npos) << e.what();
  }
}

// Found by fuzzing (fuzz/corpus/camera_txt/regression-*, calib_yaml/regression-huge-size): image
// sizes beyond int's range (1e22, inf, nan) were cast to int, which is undefined behaviour.
TEST(CalibrationText, ImageSizesOutOfRangeAreInputErrors) {
  auto dsoError = [](const std::string& text) {
    try {
      parseDsoCameraTxt(text, "camera.txt");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(dsoError("300 300 160 120 0\n1.2e22 240\n").find("line 2"), std::string::npos);
  EXPECT_NE(dsoError("300 300 160 120 0\n320 nan\n").find("line 2"), std::string::npos);
  EXPECT_NE(dsoError("300 300 160 120 0\n320 240\ncrop\ninf 240\n").find("line 4"), std::string::npos);
  EXPECT_NE(dsoError("300 300 160 120 0\n320 240\ncrop\n2.1e9 240\n").find("line 4"), std::string::npos);
  EXPECT_EQ(dsoError("300 300 160 120 0\n320 240\ncrop\n160 120\n"), "");
  for (const char* yaml : {"resolution: [2.14748e+11, 480]\nintrinsics: [1, 1, 1, 1]\n",
                           "image_width: 1e300\nimage_height: 480\ncamera_matrix: [1, 0, 1, 0, 1, 1, 0, 0, 1]\n"}) {
    try {
      parseCalibrationYaml(yaml, "huge.yaml");
      ADD_FAILURE() << "accepted " << yaml;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("at most 32768"), std::string::npos) << e.what();
    }
  }
  CameraCalibration c = eurocCam();
  c.width = 40000;
  EXPECT_THROW(c.check(), InputError);
  UndistortOptions o;
  o.out_width = o.out_height = 40000;
  EXPECT_THROW(o.check(), InputError);
}

TEST(CalibrationText, KittiProjection) {
  const std::string text = "P0: 7 0 6 0 0 7 1 0 0 0 1 0\nP1: 7 0 6 -3.8 0 7 1 0 0 0 1 0\nP2: 1 2 3\n";
  const auto P1 = parseKittiProjection(text, "P1", "calib.txt");
  ASSERT_EQ(P1.size(), 12u);
  EXPECT_EQ(P1[3], -3.8);
  auto error = [&](const std::string& t, const std::string& key) {
    try {
      parseKittiProjection(t, key, "calib.txt");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error(text, "P2").find("calib.txt: line 3: P2 needs 12 numbers, got 3"), std::string::npos) << error(text, "P2");
  EXPECT_NE(error(text, "P3").find("missing P3"), std::string::npos);
  EXPECT_NE(error("P0: 7 0 6 0 0 7 1 0 0 0 1 nan\n", "P0").find("not a number 'nan'"), std::string::npos);
}

TEST(CalibrationYaml, ReadsEurocSensorYaml) {
  const fs::path d = tempDir("yaml");
  writeFile(d / "sensor.yaml",
            "%YAML:1.0\n# comment\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n"
            "  data: [0.0, -1.0, 0.0, 0.1,\n         1.0, 0.0, 0.0, 0.2,\n         0.0, 0.0, 1.0, 0.3,\n"
            "         0.0, 0.0, 0.0, 1.0]\nrate_hz: 20\nresolution: [752, 480]\ncamera_model: pinhole\n"
            "intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv\n"
            "distortion_model: radial-tangential\ndistortion_coefficients: [-0.28, 0.07, 0.0002, 1.7e-05]\n");
  const CameraCalibration c = readCalibrationYaml((d / "sensor.yaml").string());
  EXPECT_EQ(c.width, 752);
  EXPECT_EQ(c.height, 480);
  EXPECT_DOUBLE_EQ(c.fx, 458.654);
  EXPECT_DOUBLE_EQ(c.cy, 248.375);
  EXPECT_EQ(c.model, DistortionModel::RadTan);
  ASSERT_EQ(c.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(c.distortion[3], 1.7e-05);
  EXPECT_DOUBLE_EQ(c.rate_hz, 20);
  const Vec3 x = c.T_body_cam * Vec3(1, 0, 0);  // column 0 of R plus t
  EXPECT_NEAR((x - Vec3(0.1, 1.2, 0.3)).norm(), 0, 1e-12);
  fs::remove_all(d);
}

TEST(CalibrationYaml, PlainYamlForFisheyeAndFov) {
  const fs::path d = tempDir("plain");
  writeFile(d / "fish.yaml",
            "camera_model: fisheye\nresolution: [640, 480]\nintrinsics: [190, 191, 320, 240]\n"
            "distortion_coefficients: [0.01, 0.002, -0.001, 0.0005]\n");
  CameraCalibration c = readCalibrationYaml((d / "fish.yaml").string());
  EXPECT_EQ(c.model, DistortionModel::Equidistant);
  writeFile(d / "fov.yaml", "camera_model: fov\nresolution: [640, 480]\nintrinsics: [190, 191, 320, 240]\n"
                            "distortion_coefficients: [0.9]\n");
  c = readCalibrationYaml((d / "fov.yaml").string());
  EXPECT_EQ(c.model, DistortionModel::Fov);
  writeFile(d / "pin.yaml", "resolution: [640, 480]\nintrinsics: [190, 191, 320, 240]\n");
  c = readCalibrationYaml((d / "pin.yaml").string());
  EXPECT_EQ(c.model, DistortionModel::None);
  fs::remove_all(d);
}

TEST(CalibrationYaml, KalibrCamchainAndRosCameraInfo) {
  const fs::path d = tempDir("kalibr");
  writeFile(d / "camchain.yaml",
            "cam0:\n  T_cam_imu:\n  - [1.0, 0.0, 0.0, 0.5]\n  - [0.0, 1.0, 0.0, 0.0]\n  - [0.0, 0.0, 1.0, 0.0]\n"
            "  - [0.0, 0.0, 0.0, 1.0]\n  camera_model: pinhole\n  distortion_coeffs: [0.0034, 0.0007, -0.002, 0.0002]\n"
            "  distortion_model: equidistant\n  intrinsics: [190.97, 190.98, 254.93, 256.89]\n"
            "  resolution: [512, 512]\n  rostopic: /cam0/image_raw\n");
  CameraCalibration c = readCalibrationYaml((d / "camchain.yaml").string());
  EXPECT_EQ(c.model, DistortionModel::Equidistant);
  EXPECT_EQ(c.width, 512);
  EXPECT_DOUBLE_EQ(c.fy, 190.98);
  ASSERT_EQ(c.distortion.size(), 4u);
  EXPECT_DOUBLE_EQ(c.distortion[0], 0.0034);
  EXPECT_NEAR(c.T_body_cam.translation().x(), -0.5, 1e-12);  // inverse of T_cam_imu
  writeFile(d / "ros.yaml",
            "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
            "  data: [517.3, 0, 318.6, 0, 516.5, 255.3, 0, 0, 1]\ndistortion_model: plumb_bob\n"
            "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]\n");
  c = readCalibrationYaml((d / "ros.yaml").string());
  EXPECT_EQ(c.model, DistortionModel::RadTan);
  EXPECT_DOUBLE_EQ(c.fx, 517.3);
  EXPECT_DOUBLE_EQ(c.cy, 255.3);
  EXPECT_EQ(c.height, 480);
  ASSERT_EQ(c.distortion.size(), 5u);
  EXPECT_DOUBLE_EQ(c.distortion[4], 1.1633);
  writeFile(d / "ros_bad.yaml", "image_width: 640\ncamera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}\n");
  EXPECT_THROW(readCalibrationYaml((d / "ros_bad.yaml").string()), InputError);
  fs::remove_all(d);
}

TEST(CalibrationYaml, BadFilesNameTheFileAndProblem) {
  const fs::path d = tempDir("bad");
  auto expectBad = [&](const std::string& name, const std::string& text, const std::string& what) {
    const fs::path p = d / name;
    writeFile(p, text);
    try {
      readCalibrationYaml(p.string());
      ADD_FAILURE() << name << " accepted";
    } catch (const InputError& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(p.string()), std::string::npos) << m;
      EXPECT_NE(m.find(what), std::string::npos) << m;
      EXPECT_EQ(m.find('\n'), std::string::npos) << "one line: " << m;
    }
  };
  expectBad("nointr.yaml", "resolution: [640, 480]\n", "intrinsics");
  expectBad("nores.yaml", "intrinsics: [1, 2, 3, 4]\n", "resolution");
  expectBad("nan.yaml", "resolution: [640, 480]\nintrinsics: [.nan, 2, 3, 4]\n", "intrinsics[0]");
  expectBad("nan2.yaml", "resolution: [640, 480]\nintrinsics: [nan, 2, 3, 4]\n", "intrinsics[0]");
  expectBad("three.yaml", "resolution: [640, 480]\nintrinsics: [1, 2, 3]\n", "4 values");
  expectBad("neg.yaml", "resolution: [640, 480]\nintrinsics: [-1, 2, 3, 4]\n", "positive");
  expectBad("coef.yaml",
            "resolution: [640, 480]\nintrinsics: [1, 2, 3, 4]\ndistortion_model: radtan\n"
            "distortion_coefficients: [0.1]\n",
            "4 or 5");
  expectBad("model.yaml", "resolution: [640, 480]\nintrinsics: [1, 2, 3, 4]\ndistortion_model: magic\n", "magic");
  expectBad("syntax.yaml", "resolution: [640, 480\nintrinsics: {\n", "YAML");
  expectBad("tbs.yaml", "resolution: [640, 480]\nintrinsics: [1, 2, 3, 4]\nT_BS: [1, 2, 3]\n", "T_BS");
  // Found by fuzzing (fuzz/corpus/calib_yaml/regression-model-list): a list where a name belongs
  // escaped as yaml-cpp's own exception instead of an InputError.
  expectBad("modellist.yaml", "resolution: [640, 480]\nintrinsics: [1, 2, 3, 4]\ndistortion_model: [-0.25, 0.06]\n",
            "'distortion_model' must be a name");
  expectBad("cameramap.yaml", "resolution: [640, 480]\nintrinsics: [1, 2, 3, 4]\ncamera_model: {a: 1}\n",
            "'camera_model' must be a name");
  EXPECT_THROW(readCalibrationYaml((d / "missing.yaml").string()), InputError);
  fs::remove_all(d);
}

TEST(DsoCameraTxt, ReadsRelativeFovAndAbsoluteRadTan) {
  const fs::path d = tempDir("dso");
  writeFile(d / "camera.txt", "0.535719308086809 0.669566858850269 0.493248545285398 0.500408664348414 0.897966326944875\n"
                              "1280 1024\ncrop\n640 480\n");
  DsoCameraFile f = readDsoCameraTxt((d / "camera.txt").string());
  EXPECT_EQ(f.calib.model, DistortionModel::Fov);
  EXPECT_EQ(f.calib.width, 1280);
  EXPECT_NEAR(f.calib.fx, 0.535719308086809 * 1280, 1e-9);
  EXPECT_NEAR(f.calib.cy, 0.500408664348414 * 1024 - 0.5, 1e-9);
  ASSERT_EQ(f.calib.distortion.size(), 1u);
  EXPECT_NEAR(f.calib.distortion[0], 0.897966326944875, 1e-15);
  EXPECT_EQ(f.undistort.out_width, 640);
  EXPECT_EQ(f.undistort.alpha, 0);

  // TUM monoVO's wide FOV camera cropped into 640x480: only valid pixels, a sensible focal length.
  Undistorter u(f.calib, f.undistort);
  EXPECT_EQ(u.output().width, 640);
  EXPECT_EQ(u.output().height, 480);
  for (int x = 0; x < 640; x += 4)
    for (int y : {0, 479}) {
      const Vec2 s = u.sourcePixel(Vec2(x, y));
      EXPECT_TRUE(s.x() >= 0 && s.y() >= 0 && s.x() <= 1279 && s.y() <= 1023) << x << "," << y;
    }
  EXPECT_GT(u.output().fx, 100);
  EXPECT_LT(u.output().fx, f.calib.fx);

  writeFile(d / "c2.txt", "RadTan 458.654 457.296 367.215 248.375 -0.28340811 0.07395907 0.00019359 1.76187114e-05\n"
                          "752 480\nfull\n752 480\n");
  f = readDsoCameraTxt((d / "c2.txt").string());
  EXPECT_EQ(f.calib.model, DistortionModel::RadTan);
  EXPECT_DOUBLE_EQ(f.calib.fx, 458.654);
  EXPECT_EQ(f.undistort.alpha, 1);
  writeFile(d / "c3.txt", "EquiDistant 190 190 254 256 0.003 0.0007 -0.002 0.0002\n512 512\ncrop\n512 512\n");
  EXPECT_EQ(readDsoCameraTxt((d / "c3.txt").string()).calib.model, DistortionModel::Equidistant);
  writeFile(d / "c4.txt", "Pinhole 300 300 320 240 0\n640 480\nnone\n640 480\n");
  EXPECT_EQ(readDsoCameraTxt((d / "c4.txt").string()).calib.model, DistortionModel::None);

  writeFile(d / "bad1.txt", "1 2 3\n640 480\ncrop\n640 480\n");
  EXPECT_THROW(readDsoCameraTxt((d / "bad1.txt").string()), InputError);
  writeFile(d / "bad2.txt", "RadTan 1 2 3 4 5\n640 480\ncrop\n640 480\n");
  EXPECT_THROW(readDsoCameraTxt((d / "bad2.txt").string()), InputError);
  writeFile(d / "bad3.txt", "300 300 320 240 0.9\nabc\n");
  EXPECT_THROW(readDsoCameraTxt((d / "bad3.txt").string()), InputError);
  fs::remove_all(d);
}
