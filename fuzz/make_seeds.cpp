// fuzz_make_seeds OUTDIR: writes the starting inputs of every fuzz target into OUTDIR/<target>/
// (scripts/fuzz.sh runs it). All of them are made here: small well-formed files of each format
// (numbers of our own, not copied from any dataset), the binary ones (vocabulary, zip, images)
// with the project's own writers, OpenCV's encoders and zlib.
#include <unistd.h>
#include <zlib.h>

#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "dsmloop/place/vocabulary.h"
#include "dsmloop/system/map_file.h"
#include "dsmloop/system/runner.h"
#include "fuzz_targets.h"
#include "dsmloop/util/options_io.h"

namespace fs = std::filesystem;
using Bytes = std::vector<uint8_t>;

namespace {

fs::path g_out;

void put(const std::string& target, const std::string& name, const Bytes& b) {
  const fs::path dir = g_out / target;
  fs::create_directories(dir);
  std::ofstream f(dir / name, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}
void put(const std::string& target, const std::string& name, const std::string& s) {
  put(target, name, Bytes(s.begin(), s.end()));
}

Bytes readFile(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

// --- zip -----------------------------------------------------------------------------------
void le16(Bytes& b, uint32_t v) { b.push_back(v & 0xff), b.push_back((v >> 8) & 0xff); }
void le32(Bytes& b, uint32_t v) { le16(b, v & 0xffff), le16(b, v >> 16); }

Bytes deflateRaw(const Bytes& in) {
  z_stream zs{};
  deflateInit2(&zs, 9, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
  Bytes out(deflateBound(&zs, static_cast<uLong>(in.size())));
  zs.next_in = const_cast<Bytes::value_type*>(in.data());
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = out.data();
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

struct ZipEntry {
  std::string name;
  Bytes data;
  bool deflate;
};

Bytes makeZip(const std::vector<ZipEntry>& entries) {
  Bytes z, cd;
  for (const ZipEntry& e : entries) {
    const uint32_t crc = crc32(0, e.data.data(), static_cast<uInt>(e.data.size()));
    const Bytes payload = e.deflate ? deflateRaw(e.data) : e.data;
    const uint32_t offset = static_cast<uint32_t>(z.size());
    const uint16_t method = e.deflate ? 8 : 0;
    le32(z, 0x04034b50), le16(z, 20), le16(z, 0), le16(z, method), le16(z, 0), le16(z, 0);
    le32(z, crc), le32(z, static_cast<uint32_t>(payload.size())), le32(z, static_cast<uint32_t>(e.data.size()));
    le16(z, static_cast<uint32_t>(e.name.size())), le16(z, 0);
    z.insert(z.end(), e.name.begin(), e.name.end());
    z.insert(z.end(), payload.begin(), payload.end());
    le32(cd, 0x02014b50), le16(cd, 20), le16(cd, 20), le16(cd, 0), le16(cd, method), le16(cd, 0), le16(cd, 0);
    le32(cd, crc), le32(cd, static_cast<uint32_t>(payload.size())), le32(cd, static_cast<uint32_t>(e.data.size()));
    le16(cd, static_cast<uint32_t>(e.name.size())), le16(cd, 0), le16(cd, 0), le16(cd, 0), le16(cd, 0);
    le32(cd, 0), le32(cd, offset);
    cd.insert(cd.end(), e.name.begin(), e.name.end());
  }
  const uint32_t cd_offset = static_cast<uint32_t>(z.size());
  z.insert(z.end(), cd.begin(), cd.end());
  le32(z, 0x06054b50), le16(z, 0), le16(z, 0), le16(z, static_cast<uint32_t>(entries.size()));
  le16(z, static_cast<uint32_t>(entries.size())), le32(z, static_cast<uint32_t>(cd.size())), le32(z, cd_offset);
  le16(z, 0);
  return z;
}

// --- images --------------------------------------------------------------------------------
cv::Mat pattern(int w, int h, int channels) {
  cv::Mat m(h, w, channels == 1 ? CV_8UC1 : CV_8UC3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < channels; ++c) m.ptr<uint8_t>(y)[x * channels + c] = static_cast<uint8_t>((x * 16 + y * 9 + c * 70) % 256);
  return m;
}

Bytes encode(const std::string& ext, const cv::Mat& m) {
  Bytes b;
  try {
    if (!cv::imencode(ext, m, b)) b.clear();
  } catch (const cv::Exception&) {
    b.clear();
  }
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUTDIR\n", argv[0]);
    return 2;
  }
  g_out = argv[1];

  // calib_yaml
  put("calib_yaml", "euroc_sensor.yaml",
      "%YAML:1.0\n"
      "sensor_type: camera\ncomment: seed\n"
      "T_BS:\n  cols: 4\n  rows: 4\n  data: [0.0, -1.0, 0.0, 0.05,\n         1.0, 0.0, 0.0, -0.02,\n"
      "         0.0, 0.0, 1.0, 0.01,\n         0.0, 0.0, 0.0, 1.0]\n"
      "rate_hz: 20\nresolution: [640, 480]\ncamera_model: pinhole\n"
      "intrinsics: [420.5, 421.0, 319.2, 238.7]\ndistortion_model: radial-tangential\n"
      "distortion_coefficients: [-0.25, 0.06, 0.0002, -0.0001]\n");
  put("calib_yaml", "fisheye.yaml",
      "resolution: [512, 512]\ncamera_model: fisheye\nintrinsics: [190.0, 190.5, 255.5, 256.0]\n"
      "distortion_coefficients: [0.003, 0.0007, -0.002, 0.0002]\n");
  put("calib_yaml", "fov.yaml",
      "resolution: [320, 240]\ncamera_model: fov\nintrinsics: [140.0, 146.0, 160.1, 120.2]\n"
      "distortion_coefficients: [0.93]\nrate_hz: 30.0\n");
  put("calib_yaml", "radtan_k3.yaml",
      "resolution: [40, 30]\nintrinsics: [30.0, 30.0, 19.5, 14.5]\ndistortion_model: radtan\n"
      "distortion_coefficients: {rows: 1, cols: 5, data: [-0.2, 0.05, 0.001, 0.001, -0.01]}\n");
  put("calib_yaml", "kalibr_camchain.yaml",
      "cam0:\n  camera_model: pinhole\n  intrinsics: [400.0, 401.0, 300.0, 200.0]\n"
      "  distortion_model: equidistant\n  distortion_coeffs: [0.01, -0.002, 0.001, 0.0]\n"
      "  resolution: [600, 400]\n  T_cam_imu:\n  - [1.0, 0.0, 0.0, 0.1]\n  - [0.0, 1.0, 0.0, 0.0]\n"
      "  - [0.0, 0.0, 1.0, 0.0]\n  - [0.0, 0.0, 0.0, 1.0]\n");
  put("calib_yaml", "ros_camera_info.yaml",
      "image_width: 64\nimage_height: 48\ncamera_name: seed\n"
      "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [50.0, 0.0, 31.5, 0.0, 51.0, 23.5, 0.0, 0.0, 1.0]\n"
      "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
      "  data: [0.1, -0.05, 0.0, 0.0, 0.0]\n");

  // calib_kitti
  put("calib_kitti", "calib.txt",
      "P0: 7.1e+02 0.0 6.0e+02 0.0 0.0 7.1e+02 1.8e+02 0.0 0.0 0.0 1.0 0.0\n"
      "P1: 7.1e+02 0.0 6.0e+02 -3.8e+02 0.0 7.1e+02 1.8e+02 0.0 0.0 0.0 1.0 0.0\n"
      "P2: 7.1e+02 0.0 6.0e+02 4.5e+01 0.0 7.1e+02 1.8e+02 -0.3 0.0 0.0 1.0 0.004\n"
      "P3: 7.1e+02 0.0 6.0e+02 -3.3e+02 0.0 7.1e+02 1.8e+02 2.2 0.0 0.0 1.0 0.003\n"
      "Tr: 0.0 -1.0 0.0 0.0 0.0 0.0 -1.0 -0.07 1.0 0.0 0.0 -0.3\n");

  // camera_txt
  put("camera_txt", "fov_relative.txt", "0.535 0.669 0.493 0.500 0.897\n1280 1024\ncrop\n640 480\n");
  put("camera_txt", "pinhole.txt", "Pinhole 300.0 300.0 159.5 119.5 0\n320 240\nnone\n320 240\n");
  put("camera_txt", "radtan.txt", "RadTan 400 401 319.5 239.5 -0.2 0.04 0.001 -0.001\n640 480\nfull\n");
  put("camera_txt", "equidistant.txt", "EquiDistant 0.4 0.4 0.5 0.5 0.01 0.002 -0.001 0.0\n64 48\n0.4 0.4 0.5 0.5 0\n32 24\n");
  put("camera_txt", "eight_numbers.txt", "0.6 0.8 0.5 0.5 -0.1 0.01 0 0\n60 40\ncrop\n30 20\n");

  // trajectories
  put("traj_tum", "tum.txt",
      "# timestamp tx ty tz qx qy qz qw\n"
      "1305031102.175304 1.34 0.62 1.57 0.66 0.61 -0.29 -0.32\n"
      "1305031102.211214 1.34 0.62 1.57 0.66 0.61 -0.29 -0.33\n"
      "1305031102.243211 1.34 0.63 1.57 0.65 0.61 -0.29 -0.33\n"
      "1.305031102275326e9 1.33 0.63 1.57 0.65 0.62 -0.29 -0.33\n");
  put("traj_euroc", "euroc.csv",
      "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
      "1403715273262142976,0.87,2.19,0.95,0.06,-0.83,-0.05,-0.55\n"
      "1403715273267142912,0.87,2.19,0.95,0.06,-0.83,-0.05,-0.55,0.1,0.2,0.3\n"
      "1403715273272143104,0.88,2.19,0.95,0.06,-0.83,-0.05,-0.55\n");
  put("traj_euroc", "euroc_noheader.csv", "timestamp,x,y,z,qw,qx,qy,qz\n100,0,0,0,1,0,0,0\n200,1,0,0,1,0,0,0\n");
  put("traj_kitti", "kitti.txt",
      "1.0 0.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 0.0 1.0 0.0\n"
      "9.99e-01 5.28e-04 -2.07e-03 -4.69e-02 -5.29e-04 1.00e+00 -1.72e-04 -2.84e-02 2.07e-03 1.73e-04 9.99e-01 8.58e-01\n"
      "9.99e-01 1.02e-03 -4.54e-03 -9.36e-02 -1.03e-03 1.00e+00 -2.17e-04 -5.43e-02 4.54e-03 2.22e-04 9.99e-01 1.71e+00\n");

  // vocab: small trained vocabularies written by Vocabulary::save
  {
    std::mt19937_64 rng(7);
    std::vector<std::vector<dsmloop::OrbDescriptor>> images(4);
    for (auto& im : images)
      for (int i = 0; i < 40; ++i) im.push_back({rng(), rng(), rng(), rng()});
    int n = 0;
    for (auto [k, L] : {std::pair{2, 1}, std::pair{3, 2}, std::pair{2, 3}}) {
      dsmloop::VocabularyOptions o;
      o.k = k, o.L = L;
      dsmloop::Vocabulary v = dsmloop::Vocabulary::train(images, o);
      v.setProvenance("seed k=" + std::to_string(k) + " L=" + std::to_string(L));
      const fs::path tmp = fs::temp_directory_path() / ("dsmloop_seed_" + std::to_string(::getpid()) + ".dsmvoc");
      v.save(tmp.string());
      put("vocab", "k" + std::to_string(k) + "_L" + std::to_string(L) + ".dsmvoc", readFile(tmp));
      fs::remove(tmp);
      ++n;
    }
  }

  // map_file: small maps written by writeMapFile (8-bit and float images, corners, a database
  // made with the target's vocabulary, a loop edge), and one without images or database
  {
    const dsmloop::Vocabulary& vocab = dsmloop::fuzz::fuzzVocabulary();
    std::mt19937_64 rng(11);
    for (int variant = 0; variant < 2; ++variant) {
      dsmloop::Map map;
      dsmloop::KeyframeDatabase db;
      const dsmloop::PinholeCamera cam{16, 12, 14.0, 14.5, 7.5, 5.5};
      for (int i = 0; i < 3; ++i) {
        auto k = std::make_unique<dsmloop::Keyframe>();
        k->id = i, k->frame_index = static_cast<size_t>(2 * i), k->t_ns = 1000 * i;
        k->T_world_cam = dsmloop::SE3(dsmloop::Quat::Identity(), dsmloop::Vec3(0.1 * i, 0, 0));
        if (variant == 0) {
          cv::Mat img = pattern(16, 12, 1);
          if (i == 1) img.convertTo(img, CV_32FC1);
          k->compact_image = dsmloop::CompactImage::encode(img);
        }
        for (int c = 0; c < 2; ++c) k->corners.push_back({float(c), 1.f, 0.5f, 0, {rng(), rng(), rng(), rng()}});
        for (int p = 0; p < 3; ++p) {
          dsmloop::MapPoint mp;
          mp.u = 2.f + p, mp.v = 3.f, mp.idepth = 0.5f, mp.is_corner = p == 0, mp.corner_index = p == 0 ? 1 : -1;
          k->points.push_back(mp);
        }
        if (i > 0) k->place_candidates = {{0, 0.3}};
        std::vector<dsmloop::OrbDescriptor> d;
        for (const auto& c : k->corners) d.push_back(c.descriptor);
        dsmloop::BowVector bow;
        vocab.transform(d, bow);
        db.add(i, bow);
        map.addKeyframe(std::move(k));
      }
      const fs::path tmp = fs::temp_directory_path() / ("dsmloop_seed_" + std::to_string(::getpid()) + ".map");
      dsmloop::writeMapFile(tmp.string(), map, cam, variant == 0 ? &db : nullptr, dsmloop::vocabularyFingerprint(vocab), {{2, 0}});
      put("map_file", variant == 0 ? "map.map" : "no_images.map", readFile(tmp));
      fs::remove(tmp);
    }
  }

  // zip: TUM monoVO-like images.zip with stored and deflated entries, a folder, a text file
  {
    const Bytes png = encode(".png", pattern(16, 12, 1)), jpg = encode(".jpg", pattern(16, 12, 1));
    const std::string times = "00000 0.0 20.0\n00001 0.05 20.0\n";
    put("zip", "images.zip",
        makeZip({{"images/", {}, false}, {"images/00000.png", png, false}, {"images/00001.jpg", jpg, true},
                 {"times.txt", Bytes(times.begin(), times.end()), true}}));
    put("zip", "one_stored.zip", makeZip({{"a.txt", Bytes{'h', 'i', '\n'}, false}}));
  }

  // config: the full default configuration as --print-config writes it, and small ones
  {
    const dsmloop::RunConfig cfg;
    put("config", "defaults.yaml", dsmloop::jsonToYaml(dsmloop::optionsToJson(cfg)));
    put("config", "small.yaml",
        "dataset:\n  format: euroc\n  reverse: true\n  max_frames: 100\nsystem:\n  window_size: 8\n"
        "  loop:\n    enabled: false\n  tracker:\n    levels: 4\nrealtime: yes\n");
    put("config", "empty.yaml", "# nothing\n");
    put("config", "flow.yaml", "{system: {seed: 3, corners: false, vocabulary: 'none'}, queue_capacity: 2}\n");
  }

  // image: 1 byte camera model, 8 bytes distortion, then the encoded image
  {
    const uint8_t sels[] = {0x00, 0x01, 0x05, 0x02, 0x03, 0x09, 0x11, 0x22, 0x33, 0x0a};
    const uint8_t dist[8] = {0x40, 0x20, 0x10, 0xf0, 0x08, 0x00, 0x00, 0x00};
    const char* exts[] = {".png", ".jpg", ".pgm", ".ppm", ".bmp", ".tiff", ".webp", ".jp2", ".hdr", ".ras", ".pam", ".pfm", ".exr"};
    int i = 0;
    for (const char* ext : exts) {
      for (int channels : {1, 3}) {
        cv::Mat m = std::string(ext) == ".jp2" ? pattern(32, 32, channels) : pattern(16, 12, channels);
        if (std::string(ext) == ".hdr" || std::string(ext) == ".pfm" || std::string(ext) == ".exr")
          m.convertTo(m, channels == 1 ? CV_32FC1 : CV_32FC3, 1.0 / 255);
        const Bytes enc = encode(ext, m);
        if (enc.empty()) continue;
        Bytes b;
        b.push_back(sels[i++ % std::size(sels)]);
        b.insert(b.end(), dist, dist + 8);
        b.insert(b.end(), enc.begin(), enc.end());
        put("image", std::string(ext + 1) + "_c" + std::to_string(channels), b);
      }
    }
    cv::Mat m16;  // 16-bit PNG and TIFF (decoded to 8 bits)
    pattern(16, 12, 1).convertTo(m16, CV_16U, 257);
    for (const char* ext : {".png", ".tiff"}) {
      Bytes b = {0x01, 0x10, 0xf0, 0x01, 0x02, 0x00, 0x00, 0x00, 0x00};
      const Bytes enc = encode(ext, m16);
      b.insert(b.end(), enc.begin(), enc.end());
      put("image", std::string(ext + 1) + "_16bit", b);
    }
  }
  return 0;
}
