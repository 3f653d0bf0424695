#include "dsmloop/synth/synth.h"

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "dsmloop/util/options.h"
#include "dsmloop/util/options_io.h"
#include "dsmloop/util/timer.h"
#include "rng.h"

namespace dsmloop::synth {

namespace fs = std::filesystem;

void SynthOptions::check() const {
  scene.check();
  trajectory.check();
  camera.check();
  realism.check();
  stereo.check();
  requireOption(frames >= 0, "frames", "must be >= 0 (0: the whole trajectory file)");
  requireOption(frames > 0 || !isBuiltinTrajectory(trajectory.name), "frames",
                "must be > 0 for a built-in trajectory (0 means the whole of a trajectory file)");
  requireOption(frames <= 1000000, "frames", "must be <= 1000000");
  requireOption(seed >= 0, "seed", "must be >= 0");
  requireOption(start_time_ns >= 0, "start_time_ns", "must be >= 0");
  requireOption(png_compression >= 0 && png_compression <= 9, "png_compression", "must be in [0, 9]");
}

void StereoOptions::check() const {
  requireOption(rig == "auto" || rig == "euroc" || rig == "baseline", "stereo.rig", "must be auto, euroc or baseline");
  requireOption(std::isfinite(baseline_m) && std::abs(baseline_m) >= 0.01 && std::abs(baseline_m) <= 10,
                "stereo.baseline_m", "must be in [0.01, 10] m in size");
}

namespace {
/// EuRoC MAV's cam1 (VI-Sensor, MT9M034): intrinsics, distortion and its pose in cam0's frame
/// (T_BS of cam0 inverted times T_BS of cam1 from its sensor.yaml).
void eurocCam1(SynthCameraOptions& cam1, SE3& T_cam0_cam1, bool distorted) {
  cam1.fx = 457.587;
  cam1.fy = 456.134;
  cam1.cx = 379.999;
  cam1.cy = 255.238;
  cam1.distortion = distorted ? std::vector<double>{-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05}
                              : std::vector<double>{};
  Mat4 B1;
  B1 << 0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556, 0.999598781151, 0.0130119051815,
      0.0251588363115, 0.0453689425024, -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038, 0, 0, 0, 1;
  T_cam0_cam1 = eurocCam0InBody().inverse() * SE3(B1);
}
}  // namespace

Synthesizer::~Synthesizer() = default;

Synthesizer::Synthesizer(const SynthOptions& options) : opt_(options) {
  opt_.check();
  const uint64_t seed = static_cast<uint64_t>(opt_.seed);
  if (sceneNeedsPath(opt_.scene.name)) {
    // The scene is built around the path: the trajectory first, at its own coordinates.
    if (isBuiltinTrajectory(opt_.trajectory.name))
      throw InputError("scene " + opt_.scene.name + " is built around a trajectory file; '" + opt_.trajectory.name +
                       "' is a built-in trajectory (give --trajectory FILE)");
    TrajectoryOptions to = opt_.trajectory;
    to.fit = false;
    trajectory_ = loadTrajectoryFile(to, Scene{});
  } else {
    scene_ = std::make_unique<Scene>(buildScene(opt_.scene, seed));
    trajectory_ = makeTrajectory(opt_.trajectory, *scene_);
  }
  if (opt_.frames == 0) {
    const double span = trajectory_->duration() - opt_.trajectory.start_s;
    if (!(span >= 0)) throw InputError(opt_.trajectory.name, fmt::format("starts at start_s {} beyond its end", opt_.trajectory.start_s));
    opt_.frames = static_cast<int>(std::floor(span * opt_.camera.rate_hz + 1e-9)) + 1;
  }
  const double last = timeS(size() - 1);
  if (last > trajectory_->duration() + 1e-9) {
    const long available =
        static_cast<long>(std::floor((trajectory_->duration() - opt_.trajectory.start_s) * opt_.camera.rate_hz)) + 1;
    throw InputError(opt_.trajectory.name, fmt::format("covers {:.3f} s: {} frames at {} Hz from start_s {}, {} asked for",
                                                       trajectory_->duration(), std::max(0L, available),
                                                       opt_.camera.rate_hz, opt_.trajectory.start_s, opt_.frames));
  }
  if (!scene_) {
    std::vector<SE3> path(size());
    for (size_t k = 0; k < size(); ++k) path[k] = pose(k);
    scene_ = std::make_unique<Scene>(buildScene(opt_.scene, seed, path));
  }
  camera_ = std::make_unique<SynthCamera>(opt_.camera);
  renderer_ = std::make_unique<Renderer>(*scene_, *camera_);
  if (opt_.stereo.enabled) {
    SynthCameraOptions c1 = opt_.camera;
    const bool euroc =
        opt_.stereo.rig == "euroc" || (opt_.stereo.rig == "auto" && opt_.camera.width == 752 && opt_.camera.height == 480);
    if (euroc) eurocCam1(c1, T_cam0_cam1_, !opt_.camera.distortion.empty());
    else T_cam0_cam1_ = SE3(Mat3::Identity(), Vec3(opt_.stereo.baseline_m, 0, 0));
    cam1_ = std::make_unique<SynthCamera>(c1);
    renderer1_ = std::make_unique<Renderer>(*scene_, *cam1_);
  }
  exposures_.assign(size(), opt_.realism.exposure);
  if (opt_.realism.auto_exposure) {
    // Light meter: the mean irradiance of each frame from a 1/8-resolution render.
    SynthCameraOptions mo = opt_.camera;
    mo.width = std::max(8, opt_.camera.width / 8);
    mo.height = std::max(8, opt_.camera.height / 8);
    const double sx = static_cast<double>(mo.width) / opt_.camera.width;
    const double sy = static_cast<double>(mo.height) / opt_.camera.height;
    mo.fx *= sx;
    mo.fy *= sy;
    mo.cx = (opt_.camera.cx + 0.5) * sx - 0.5;
    mo.cy = (opt_.camera.cy + 0.5) * sy - 0.5;
    const SynthCamera meter_cam(mo);
    const Renderer meter(*scene_, meter_cam);
    std::vector<double> mean(size());
    tbb::parallel_for(size_t{0}, size(), [&](size_t k) {
      cv::Mat irr;
      meter.renderIrradiance(pose(k), irr, nullptr, nullptr, false);
      mean[k] = std::max(1e-3, cv::mean(irr)[0]);
    });
    const double target = opt_.realism.ae_target, speed = opt_.realism.ae_speed;
    double e = target / mean[0];
    for (size_t k = 0; k < size(); ++k) {
      if (k > 0) e *= std::pow(target / (e * mean[k - 1]), speed);  // reacts to the previous frame
      e = std::clamp(e, 0.02, 50.0);
      exposures_[k] = e;
    }
  }
}

double Synthesizer::timeS(size_t k) const {
  return opt_.trajectory.start_s + static_cast<double>(k) / opt_.camera.rate_hz;
}

int64_t Synthesizer::timestampNs(size_t k) const {
  return opt_.start_time_ns + std::llround(static_cast<double>(k) * 1e9 / opt_.camera.rate_hz);
}

RenderedFrame Synthesizer::renderFrame(size_t k, int cam) const {
  if (cam < 0 || cam >= cameras()) throw InputError(fmt::format("synth: no camera {} (the sequence has {})", cam, cameras()));
  const RealismOptions& re = opt_.realism;
  const SE3& T_c0_c = T_cam0_cam1_;
  auto at = [&](double t) { return cam == 0 ? trajectory_->poseAt(t) : trajectory_->poseAt(t) * T_c0_c; };
  std::vector<SE3> blur;
  if (re.motion_blur_samples > 1 && re.exposure_time_s > 0) {
    const double t = timeS(k);
    for (int i = 0; i < re.motion_blur_samples; ++i) {
      const double ti = t - 0.5 * re.exposure_time_s + (i + 0.5) * re.exposure_time_s / re.motion_blur_samples;
      blur.push_back(at(std::max(0.0, ti)));
    }
  }
  // cam0 keeps its noise seeds of the mono sequences; cam1 has its own.
  const uint64_t noise = Rng::mix(static_cast<uint64_t>(opt_.seed), (cam == 0 ? 1000003 : 7000003) + k);
  return renderer(cam).render(at(timeS(k)), re, exposures_[k], noise, blur);
}

CameraCalibration Synthesizer::calibration(int cam) const {
  CameraCalibration c = camera(cam).calibration();
  if (cam == 1) c.T_body_cam = T_cam0_cam1_;
  return c;
}

RenderedFrame Synthesizer::renderAt(const SE3& T_world_cam) const { return renderer_->render(T_world_cam); }

RenderedFrame Synthesizer::renderAt(const SE3& T_world_cam, const RealismOptions& realism, double exposure,
                                    uint64_t noise_seed) const {
  realism.check();
  return renderer_->render(T_world_cam, realism, exposure, noise_seed);
}

Trajectory Synthesizer::groundTruth() const {
  Trajectory t;
  for (size_t k = 0; k < size(); ++k) t.push_back(timestampNs(k), pose(k));
  return t;
}

namespace {

void writeText(const fs::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  f.close();
  if (!f) throw InputError(path.string(), "cannot write");
}

void makeDirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec || !fs::is_directory(p)) throw InputError(p.string(), "cannot create directory" + (ec ? ": " + ec.message() : ""));
}

std::string list(const std::vector<double>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + fmt::format("{}", v[i]);
  return s + "]";
}

std::string sensorYaml(const SynthOptions& o, const SynthCameraOptions& c, const SE3& T_body_cam, int cam,
                       const std::string& texture_source) {
  std::vector<double> dist = c.distortion;
  if (dist.empty()) dist = {0.0, 0.0, 0.0, 0.0};
  const Mat4 T = T_body_cam.matrix();
  std::string s;
  s += "%YAML:1.0\n";
  s += "# Rendered by dsmloop synth: exact pinhole + radial-tangential camera, pixel centres at integer\n";
  s += cam == 0 ? "# coordinates. The ground truth is the camera itself (T_BS identity).\n"
                : "# coordinates. The ground truth is cam0's pose; T_BS is this camera's pose in cam0's frame.\n";
  s += "sensor_type: camera\n";
  s += fmt::format("comment: dsmloop synth cam{} scene {} trajectory {} seed {} textures {}\n", cam, o.scene.name,
                   fs::path(o.trajectory.name).filename().string(), o.seed, texture_source);
  s += "T_BS:\n  cols: 4\n  rows: 4\n  data: [";
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k)
      s += fmt::format("{:.17g}{}", T(r, k), r == 3 && k == 3 ? "]\n" : (k == 3 ? ",\n         " : ", "));
  s += fmt::format("rate_hz: {}\n", c.rate_hz);
  s += fmt::format("resolution: [{}, {}]\n", c.width, c.height);
  s += "camera_model: pinhole\n";
  s += fmt::format("intrinsics: [{}, {}, {}, {}] #fu, fv, cu, cv\n", c.fx, c.fy, c.cx, c.cy);
  s += "distortion_model: radial-tangential\n";
  s += "distortion_coefficients: " + list(dist) + "\n";
  return s;
}

}  // namespace

SynthResult renderDataset(const SynthOptions& options, const std::string& out_dir,
                          const std::function<void(size_t, size_t)>& progress) {
  Timer wall;
  const Synthesizer synth(options);
  const SynthOptions& o = synth.options();
  const fs::path root(out_dir);
  const int ncam = synth.cameras();
  auto camDir = [&](int c) { return root / "mav0" / ("cam" + std::to_string(c)); };
  const fs::path gt_dir = root / "mav0" / "state_groundtruth_estimate0";
  for (int c = 0; c < ncam; ++c) {
    makeDirs(camDir(c) / "data");
    if (o.write_depth) makeDirs(camDir(c) / "depth");
  }
  makeDirs(gt_dir);

  SynthResult res;
  res.out_dir = out_dir;
  res.frames = synth.size();
  res.cameras = ncam;
  res.calibration = synth.calibration();
  res.texture_source = synth.scene().texture_source;
  res.trajectory = synth.trajectory().describe();
  res.ground_truth = synth.groundTruth();

  // Metadata first (small, and it fails early on an unwritable folder).
  {
    std::string csv = "#timestamp [ns],filename\n", exp = "#timestamp [ns],exposure (relative gain)\n";
    for (size_t k = 0; k < synth.size(); ++k) {
      csv += fmt::format("{},{}.png\n", synth.timestampNs(k), synth.timestampNs(k));
      exp += fmt::format("{},{:.9g}\n", synth.timestampNs(k), synth.exposure(k));
    }
    for (int c = 0; c < ncam; ++c) {
      writeText(camDir(c) / "sensor.yaml",
                sensorYaml(o, synth.camera(c).options(), synth.calibration(c).T_body_cam, c, res.texture_source));
      writeText(camDir(c) / "data.csv", csv);
      writeText(camDir(c) / "exposure.csv", exp);
    }
  }
  {
    std::string csv =
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
        "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], "
        "b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]\n";
    for (size_t k = 0; k < res.ground_truth.size(); ++k) {
      const SE3& T = res.ground_truth.T_world_cam[k];
      const Quat& q = T.quat();
      const Vec3& p = T.translation();
      csv += fmt::format("{},{:.9f},{:.9f},{:.9f},{:.9f},{:.9f},{:.9f},{:.9f},0,0,0,0,0,0,0,0,0\n",
                         res.ground_truth.t_ns[k], p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z());
    }
    writeText(gt_dir / "data.csv", csv);
  }
  writeTrajectory((root / "groundtruth_tum.txt").string(), res.ground_truth, TrajectoryFormat::Tum);
  {
    std::string y = "# dsmloop synth configuration (load with dsmloop synth --config FILE)\n";
    y += "# textures: " + res.texture_source + "\n";
    y += "# trajectory: " + res.trajectory + "\n";
    y += jsonToYaml(optionsToJson(o));
    writeText(root / "synth_config.yaml", y);
  }
  for (int c = 0; c < ncam; ++c) {
    const fs::path cam = camDir(c);
    if (o.realism.gamma != 1.0) {
      // The inverse response as TUM monoVO's pcalib.txt: the renderer writes 255 * B^(1/gamma) for
      // the exposed irradiance B in [0, 1], so G^-1(I) = 255 * (I / 255)^gamma.
      std::string line;
      for (int i = 0; i < 256; ++i) line += fmt::format("{}{:.6f}", i ? " " : "", 255.0 * std::pow(i / 255.0, o.realism.gamma));
      writeText(cam / "pcalib.txt", line + "\n");
    }
    if (o.realism.vignetting > 0) {
      cv::Mat v = synth.renderer(c).vignette(o.realism.vignetting), v16;
      v.convertTo(v16, CV_16U, 65535.0);
      if (!cv::imwrite((cam / "vignette.png").string(), v16)) throw InputError((cam / "vignette.png").string(), "cannot write");
    }
  }

  // Frames: rendered and written in parallel chunks (each frame is independent and
  // deterministic, so the files do not depend on the scheduling).
  // Huffman-only deflate: as fast as the default strategy at level 1, 20% smaller files.
  const std::vector<int> png = {cv::IMWRITE_PNG_COMPRESSION, o.png_compression, cv::IMWRITE_PNG_STRATEGY,
                                cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY};
  std::atomic<int64_t> render_us{0}, write_us{0};
  const size_t chunk = 8;
  const size_t nc = static_cast<size_t>(ncam);
  for (size_t first = 0; first < synth.size(); first += chunk) {
    const size_t last = std::min(synth.size(), first + chunk);
    std::vector<std::string> errors((last - first) * nc);
    // One task per (frame, camera).
    tbb::parallel_for(first * nc, last * nc, [&](size_t task) {
      const size_t k = task / nc;
      const int c = static_cast<int>(task % nc);
      const fs::path data = camDir(c) / "data", depth_dir = camDir(c) / "depth";
      std::string& error = errors[task - first * nc];
      Timer t;
      const RenderedFrame f = synth.renderFrame(k, c);
      render_us += static_cast<int64_t>(t.elapsedMs() * 1000);
      t.reset();
      const std::string name = fmt::format("{}.png", synth.timestampNs(k));
      try {
        if (!cv::imwrite((data / name).string(), f.image, png)) error = (data / name).string();
        if (o.write_depth) {
          cv::Mat mm(f.depth.size(), CV_16U);
          for (int y = 0; y < f.depth.rows; ++y) {
            const float* d = f.depth.ptr<float>(y);
            uint16_t* m = mm.ptr<uint16_t>(y);
            for (int x = 0; x < f.depth.cols; ++x)
              m[x] = static_cast<uint16_t>(std::clamp(std::lround(d[x] * 1000.0f), 0L, 65535L));
          }
          if (!cv::imwrite((depth_dir / name).string(), mm, png)) error = (depth_dir / name).string();
        }
      } catch (const cv::Exception&) {
        error = (data / name).string();
      }
      write_us += static_cast<int64_t>(t.elapsedMs() * 1000);
    });
    for (const std::string& e : errors)
      if (!e.empty()) throw InputError(e, "cannot write image");
    if (progress) progress(last, synth.size());
  }
  res.render_ms = static_cast<double>(render_us.load()) / 1000.0;
  res.write_ms = static_cast<double>(write_us.load()) / 1000.0;
  res.wall_s = wall.elapsedMs() / 1000.0;
  return res;
}

}  // namespace dsmloop::synth
