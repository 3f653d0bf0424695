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
  requireOption(frames > 0, "frames", "must be > 0");
  requireOption(frames <= 1000000, "frames", "must be <= 1000000");
  requireOption(seed >= 0, "seed", "must be >= 0");
  requireOption(start_time_ns >= 0, "start_time_ns", "must be >= 0");
  requireOption(png_compression >= 0 && png_compression <= 9, "png_compression", "must be in [0, 9]");
}

Synthesizer::~Synthesizer() = default;

Synthesizer::Synthesizer(const SynthOptions& options) : opt_(options) {
  opt_.check();
  const uint64_t seed = static_cast<uint64_t>(opt_.seed);
  scene_ = std::make_unique<Scene>(buildScene(opt_.scene, seed));
  camera_ = std::make_unique<SynthCamera>(opt_.camera);
  renderer_ = std::make_unique<Renderer>(*scene_, *camera_);
  trajectory_ = makeTrajectory(opt_.trajectory, *scene_);
  const double last = timeS(size() - 1);
  if (last > trajectory_->duration() + 1e-9) {
    const long available =
        static_cast<long>(std::floor((trajectory_->duration() - opt_.trajectory.start_s) * opt_.camera.rate_hz)) + 1;
    throw InputError(opt_.trajectory.name, fmt::format("covers {:.3f} s: {} frames at {} Hz from start_s {}, {} asked for",
                                                       trajectory_->duration(), std::max(0L, available),
                                                       opt_.camera.rate_hz, opt_.trajectory.start_s, opt_.frames));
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

RenderedFrame Synthesizer::renderFrame(size_t k) const {
  const RealismOptions& re = opt_.realism;
  std::vector<SE3> blur;
  if (re.motion_blur_samples > 1 && re.exposure_time_s > 0) {
    const double t = timeS(k);
    for (int i = 0; i < re.motion_blur_samples; ++i) {
      const double ti = t - 0.5 * re.exposure_time_s + (i + 0.5) * re.exposure_time_s / re.motion_blur_samples;
      blur.push_back(trajectory_->poseAt(std::max(0.0, ti)));
    }
  }
  return renderer_->render(pose(k), re, exposures_[k], Rng::mix(static_cast<uint64_t>(opt_.seed), 1000003 + k), blur);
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

std::string sensorYaml(const SynthOptions& o, const std::string& texture_source) {
  const auto& c = o.camera;
  std::vector<double> dist = c.distortion;
  if (dist.empty()) dist = {0.0, 0.0, 0.0, 0.0};
  std::string s;
  s += "%YAML:1.0\n";
  s += "# Rendered by dsmloop synth: exact pinhole + radial-tangential camera, pixel centres at integer\n";
  s += "# coordinates. The ground truth is the camera itself (T_BS identity).\n";
  s += "sensor_type: camera\n";
  s += fmt::format("comment: dsmloop synth scene {} trajectory {} seed {} textures {}\n", o.scene.name,
                   fs::path(o.trajectory.name).filename().string(), o.seed, texture_source);
  s += "T_BS:\n  cols: 4\n  rows: 4\n";
  s += "  data: [1.0, 0.0, 0.0, 0.0,\n         0.0, 1.0, 0.0, 0.0,\n         0.0, 0.0, 1.0, 0.0,\n"
       "         0.0, 0.0, 0.0, 1.0]\n";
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
  const fs::path cam = root / "mav0" / "cam0";
  const fs::path data = cam / "data";
  const fs::path depth_dir = cam / "depth";
  const fs::path gt_dir = root / "mav0" / "state_groundtruth_estimate0";
  makeDirs(data);
  makeDirs(gt_dir);
  if (o.write_depth) makeDirs(depth_dir);

  SynthResult res;
  res.out_dir = out_dir;
  res.frames = synth.size();
  res.calibration = synth.calibration();
  res.texture_source = synth.scene().texture_source;
  res.trajectory = synth.trajectory().describe();
  res.ground_truth = synth.groundTruth();

  // Metadata first (small, and it fails early on an unwritable folder).
  writeText(cam / "sensor.yaml", sensorYaml(o, res.texture_source));
  {
    std::string csv = "#timestamp [ns],filename\n", exp = "#timestamp [ns],exposure (relative gain)\n";
    for (size_t k = 0; k < synth.size(); ++k) {
      csv += fmt::format("{},{}.png\n", synth.timestampNs(k), synth.timestampNs(k));
      exp += fmt::format("{},{:.9g}\n", synth.timestampNs(k), synth.exposure(k));
    }
    writeText(cam / "data.csv", csv);
    writeText(cam / "exposure.csv", exp);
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
  if (o.realism.gamma != 1.0) {
    // The inverse response as TUM monoVO's pcalib.txt: the renderer writes 255 * B^(1/gamma) for
    // the exposed irradiance B in [0, 1], so G^-1(I) = 255 * (I / 255)^gamma.
    std::string line;
    for (int i = 0; i < 256; ++i) line += fmt::format("{}{:.6f}", i ? " " : "", 255.0 * std::pow(i / 255.0, o.realism.gamma));
    writeText(cam / "pcalib.txt", line + "\n");
  }
  if (o.realism.vignetting > 0) {
    cv::Mat v = synth.renderer().vignette(o.realism.vignetting), v16;
    v.convertTo(v16, CV_16U, 65535.0);
    if (!cv::imwrite((cam / "vignette.png").string(), v16)) throw InputError((cam / "vignette.png").string(), "cannot write");
  }

  // Frames: rendered and written in parallel chunks (each frame is independent and
  // deterministic, so the files do not depend on the scheduling).
  // Huffman-only deflate: as fast as the default strategy at level 1, 20% smaller files.
  const std::vector<int> png = {cv::IMWRITE_PNG_COMPRESSION, o.png_compression, cv::IMWRITE_PNG_STRATEGY,
                                cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY};
  std::atomic<int64_t> render_us{0}, write_us{0};
  const size_t chunk = 8;
  for (size_t first = 0; first < synth.size(); first += chunk) {
    const size_t last = std::min(synth.size(), first + chunk);
    std::vector<std::string> errors(last - first);
    tbb::parallel_for(first, last, [&](size_t k) {
      Timer t;
      const RenderedFrame f = synth.renderFrame(k);
      render_us += static_cast<int64_t>(t.elapsedMs() * 1000);
      t.reset();
      const std::string name = fmt::format("{}.png", synth.timestampNs(k));
      try {
        if (!cv::imwrite((data / name).string(), f.image, png)) errors[k - first] = (data / name).string();
        if (o.write_depth) {
          cv::Mat mm(f.depth.size(), CV_16U);
          for (int y = 0; y < f.depth.rows; ++y) {
            const float* d = f.depth.ptr<float>(y);
            uint16_t* m = mm.ptr<uint16_t>(y);
            for (int x = 0; x < f.depth.cols; ++x)
              m[x] = static_cast<uint16_t>(std::clamp(std::lround(d[x] * 1000.0f), 0L, 65535L));
          }
          if (!cv::imwrite((depth_dir / name).string(), mm, png)) errors[k - first] = (depth_dir / name).string();
        }
      } catch (const cv::Exception&) {
        errors[k - first] = (data / name).string();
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
