// Place recognition benchmarks.
//
//   place_bench speed [--vocab FILE] [--images DIR]
//       timings: corner extraction, ORB extraction, BoW transform of 1000 descriptors, database
//       query against 10,000 keyframes.
//   place_bench pr DATASET --out CSV [--vocab FILE] [--every 5] [--gap 30] [--features corners|orb]
//                  [--max-dist 0.1] [--max-angle 15] [--min-score S] [--fast-threshold T]
//                  [--cell-share F]
//       place recognition against ground truth: every `every`-th frame is a keyframe; each keyframe
//       queries the database of keyframes at least `gap` keyframes older; writes one CSV line per
//       query (top candidate, its scores, whether it is a true revisit); bench/place_pr.py turns
//       the CSV into precision/recall figures and a plot.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "dsmloop/io/dataset.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/place/database.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/timer.h"
#include "bench_args.h"

namespace fs = std::filesystem;
using namespace dsmloop;
using dsmloop::bench::ArgReader;

namespace {

/// The source tree, assuming the usual build/bench/place_bench layout.
std::string sourceDir() {
#ifdef DSMLOOP_SOURCE_DIR
  return DSMLOOP_SOURCE_DIR;
#else
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : (exe.parent_path() / ".." / "..").lexically_normal().string();
#endif
}

struct Args {
  std::string mode, dataset, out, vocab, images, features = "corners";
  int every = 5, gap = 30;
  double max_dist = 0.1, max_angle = 15.0;
  CornerOptions corners;  ///< --min-score, --fast-threshold, --cell-share for experiments
};

constexpr const char* kUsage =
    "usage: place_bench speed [--vocab FILE] [--images DIR]\n"
    "       place_bench pr DATASET --out CSV [--vocab FILE] [--every N] [--gap N]\n"
    "                  [--features corners|orb] [--max-dist M] [--max-angle DEG]\n"
    "                  [--min-score S] [--fast-threshold T] [--cell-share F]  (corner options)";

Args parse(int argc, char** argv) {
  Args a;
  ArgReader r(argc, argv, kUsage, 2);
  if (argc < 2) r.usage();
  a.mode = argv[1];
  while (r.next()) {
    if (r.is("--vocab")) a.vocab = r.value();
    else if (r.is("--images")) a.images = r.value();
    else if (r.is("--out")) a.out = r.value();
    else if (r.is("--features")) a.features = r.value();
    else if (r.is("--every")) a.every = r.intValue(1);
    else if (r.is("--gap")) a.gap = r.intValue(1);
    else if (r.is("--max-dist")) a.max_dist = r.doubleValue();
    else if (r.is("--max-angle")) a.max_angle = r.doubleValue();
    else if (r.is("--min-score")) a.corners.min_score = r.doubleValue();
    else if (r.is("--fast-threshold")) a.corners.fast_threshold = r.intValue();
    else if (r.is("--cell-share")) a.corners.max_cell_share = r.doubleValue();
    else r.positional(a.dataset);
  }
  if (a.mode != "speed" && a.mode != "pr") r.usage();
  if (a.mode == "pr" && (a.dataset.empty() || a.out.empty())) r.usage();
  if (a.features != "corners" && a.features != "orb") r.usage();
    try {
    a.corners.check();
  } catch (const InputError& e) {
    std::fprintf(stderr, "place_bench: %s\n", e.what());
    std::exit(2);
  }
  return a;
}

std::vector<OrbDescriptor> featuresOf(const cv::Mat& grey, const std::string& kind,
                                      const CornerOptions& co = {}) {
  std::vector<OrbDescriptor> d;
  if (kind == "corners") {
    for (const Corner& c : extractCorners(grey, co).corners) d.push_back(c.descriptor);
  } else {
    for (const Corner& c : extractOrbFeatures(grey)) d.push_back(c.descriptor);
  }
  return d;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

std::vector<cv::Mat> loadBenchImages(const std::string& dir_hint) {
  std::vector<std::string> dirs;
  if (!dir_hint.empty()) dirs.push_back(dir_hint);
  dirs.push_back(sourceDir() + "/../shared/data/desk_checkerboard/mav0/cam0/data");
  dirs.push_back("/usr/share/visp-images-data/ViSP-images/mbt/cube");
  for (const std::string& d : dirs) {
    std::error_code ec;
    if (!fs::is_directory(d, ec)) continue;
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(d, ec)) {
      const std::string ext = e.path().extension().string();
      if (ext == ".png" || ext == ".jpg" || ext == ".pgm") files.push_back(e.path().string());
    }
    std::sort(files.begin(), files.end());
    std::vector<cv::Mat> out;
    for (size_t i = 0; i < files.size() && out.size() < 200; i += std::max<size_t>(1, files.size() / 200)) {
      cv::Mat g = cv::imread(files[i], cv::IMREAD_GRAYSCALE);
      if (!g.empty()) out.push_back(g);
    }
    if (!out.empty()) {
      std::printf("images: %zu from %s (%dx%d)\n", out.size(), d.c_str(), out[0].cols, out[0].rows);
      return out;
    }
  }
  throw InputError("place_bench: no benchmark images found (give --images DIR)");
}

int runSpeed(const Args& a) {
  const std::string vpath = a.vocab.empty() ? defaultVocabularyPath(sourceDir()) : a.vocab;
  const Vocabulary voc = Vocabulary::load(vpath);
  std::printf("vocabulary: %s (k=%d L=%d, %zu words)\n", vpath.c_str(), voc.k(), voc.L(), voc.numWords());
  const std::vector<cv::Mat> images = loadBenchImages(a.images);

  // Corner extraction and ORB extraction.
  std::vector<double> t_corners, t_orb;
  size_t n_corners = 0, n_cells = 0;
  for (size_t i = 0; i < std::min<size_t>(images.size(), 50); ++i) {
    Timer t;
    const CornerSet cs = extractCorners(images[i]);
    t_corners.push_back(t.elapsedMs());
    n_corners += cs.corners.size();
    n_cells += static_cast<size_t>(cs.numCells());
    t.reset();
    const auto f = extractOrbFeatures(images[i]);
    t_orb.push_back(t.elapsedMs());
  }
  std::printf("extractCorners: median %.3f ms per image, %.1f corners per image (%.1f%% of the cells)\n",
              median(t_corners), static_cast<double>(n_corners) / static_cast<double>(t_corners.size()),
              100.0 * static_cast<double>(n_corners) / static_cast<double>(n_cells));
  std::printf("extractOrbFeatures (1000, 8 levels): median %.3f ms per image\n", median(t_orb));

  // BoW transform of 1000 descriptors.
  std::vector<OrbDescriptor> d1000;
  for (const cv::Mat& im : images) {
    for (const Corner& c : extractOrbFeatures(im)) d1000.push_back(c.descriptor);
    if (d1000.size() >= 1000) break;
  }
  d1000.resize(1000);
  std::vector<double> t_bow, t_bow_fv;
  BowVector bow;
  FeatureVector fv;
  for (int r = 0; r < 300; ++r) {
    Timer t;
    voc.transform(d1000, bow);
    t_bow.push_back(t.elapsedMs());
    t.reset();
    voc.transform(d1000, bow, &fv, 2);
    t_bow_fv.push_back(t.elapsedMs());
  }
  std::printf("transform 1000 descriptors: median %.3f ms (with direct index at depth 2: %.3f ms), %zu words\n",
              median(t_bow), median(t_bow_fv), bow.size());

  // Database of 10,000 keyframes: each a random 300-descriptor subset of one image's corner + ORB
  // features with 10 random bit flips per descriptor (so no two are identical).
  std::vector<std::vector<OrbDescriptor>> pool;
  for (const cv::Mat& im : images) {
    std::vector<OrbDescriptor> d = featuresOf(im, "corners");
    for (const Corner& c : extractOrbFeatures(im)) d.push_back(c.descriptor);
    pool.push_back(std::move(d));
  }
  std::mt19937_64 rng(42);
  KeyframeDatabase db;
  std::vector<BowVector> queries;
  Timer tb;
  for (int k = 0; k < 10000; ++k) {
    const auto& src = pool[rng() % pool.size()];
    std::vector<OrbDescriptor> d;
    for (int j = 0; j < 300; ++j) {
      OrbDescriptor x = src[rng() % src.size()];
      for (int f = 0; f < 10; ++f) {
        const int b = static_cast<int>(rng() % 256);
        x[static_cast<size_t>(b / 64)] ^= 1ull << (b % 64);
      }
      d.push_back(x);
    }
    BowVector v = voc.transform(d);
    if (k % 100 == 0) queries.push_back(v);
    db.add(k, v);
  }
  std::printf("database: 10000 keyframes built in %.0f ms\n", tb.elapsedMs());
  std::vector<double> t_q;
  PlaceQueryOptions qo;
  qo.top_n = 10;
  size_t self_first = 0;
  for (size_t i = 0; i < queries.size(); ++i) {
    Timer t;
    const auto c = db.query(queries[i], qo, 0.0, [](KeyframeId id) { return id % 7 == 0; });
    t_q.push_back(t.elapsedMs());
    self_first += !c.empty() && c[0].id == static_cast<KeyframeId>(100 * i);
  }
  std::vector<double> sorted = t_q;
  std::sort(sorted.begin(), sorted.end());
  std::printf("query against 10000 keyframes (top 10, exclusion predicate): median %.3f ms, max %.3f ms; "
              "itself first in %zu of %zu (the excluded ones cannot be)\n",
              median(t_q), sorted.back(), self_first, queries.size());
  return 0;
}

double angleDeg(const SE3& a, const SE3& b) {
  const Eigen::Quaterniond d = a.quat().conjugate() * b.quat();
  return 2.0 * std::atan2(d.vec().norm(), std::abs(d.w())) * 180.0 / M_PI;
}

int runPr(const Args& a) {
  const std::string vpath = a.vocab.empty() ? defaultVocabularyPath(sourceDir()) : a.vocab;
  const Vocabulary voc = Vocabulary::load(vpath);
  const auto ds = openDataset(a.dataset);
  const auto gt = ds->groundTruth();
  if (!gt || gt->empty()) throw InputError(a.dataset, "no ground truth");
  // Ground truth pose per frame by timestamp (nearest within 1 ms).
  std::vector<size_t> frames;
  std::vector<SE3> poses;
  for (size_t i = 0; i < ds->size(); i += static_cast<size_t>(a.every)) {
    const int64_t t = ds->timestampNs(i);
    auto it = std::lower_bound(gt->t_ns.begin(), gt->t_ns.end(), t);
    size_t best = SIZE_MAX;
    int64_t bd = 1000000;
    for (auto j : {it, it == gt->t_ns.begin() ? it : it - 1}) {
      if (j == gt->t_ns.end()) continue;
      const int64_t d = std::llabs(*j - t);
      if (d <= bd) { bd = d; best = static_cast<size_t>(j - gt->t_ns.begin()); }
    }
    if (best == SIZE_MAX) continue;
    frames.push_back(i);
    poses.push_back(gt->T_world_cam[best]);
  }
  std::vector<BowVector> bows;
  size_t n_feat = 0;
  for (size_t f : frames) {
    const auto d = featuresOf(ds->loadImage(f), a.features, a.corners);
    n_feat += d.size();
    bows.push_back(voc.transform(d));
  }
  std::printf("%s: %zu keyframes (every %d-th frame), %.1f %s features per keyframe, vocabulary %s\n",
              a.dataset.c_str(), frames.size(), a.every,
              static_cast<double>(n_feat) / static_cast<double>(frames.size()), a.features.c_str(),
              vpath.c_str());
  std::ofstream out(a.out);
  if (!out) throw InputError(a.out, "cannot open for writing");
  out << "# dataset=" << a.dataset << " every=" << a.every << " gap=" << a.gap
      << " features=" << a.features << " max_dist=" << a.max_dist << " max_angle=" << a.max_angle << "\n";
  out << "query,frame,has_revisit,candidate,cand_frame,score,normalised,reference,dist_m,angle_deg,true_positive\n";
  KeyframeDatabase db;
  PlaceQueryOptions qo;
  qo.top_n = 1;
  size_t n_queries = 0, n_revisit = 0, n_tp = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    if (i >= static_cast<size_t>(a.gap)) db.add(static_cast<KeyframeId>(i - a.gap), bows[i - a.gap]);
    if (db.size() == 0) continue;
    bool has_revisit = false;
    for (size_t j = 0; j + a.gap <= i; ++j)
      if ((poses[i].translation() - poses[j].translation()).norm() <= a.max_dist &&
          angleDeg(poses[i], poses[j]) <= a.max_angle)
        has_revisit = true;
    const double reference = i > 0 ? Vocabulary::score(bows[i], bows[i - 1]) : 0.0;
    const auto c = db.query(bows[i], qo, reference);
    ++n_queries;
    n_revisit += has_revisit;
    if (c.empty()) {
      out << i << "," << frames[i] << "," << has_revisit << ",-1,-1,0,0," << reference << ",,,0\n";
      continue;
    }
    const size_t j = static_cast<size_t>(c[0].id);
    const double dist = (poses[i].translation() - poses[j].translation()).norm();
    const double ang = angleDeg(poses[i], poses[j]);
    const bool tp = dist <= a.max_dist && ang <= a.max_angle;
    n_tp += tp;
    out << i << "," << frames[i] << "," << has_revisit << "," << j << "," << frames[j] << ","
        << c[0].score << "," << c[0].normalised << "," << reference << "," << dist << "," << ang << ","
        << tp << "\n";
  }
  std::printf("%zu queries, %zu with a true revisit in the database (within %.3f m and %.1f deg), "
              "top candidate correct for %zu (at threshold 0)\n",
              n_queries, n_revisit, a.max_dist, a.max_angle, n_tp);
  std::printf("wrote %s\n", a.out.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse(argc, argv);
  try {
    return a.mode == "speed" ? runSpeed(a) : runPr(a);
  } catch (const InputError& e) {
    std::fprintf(stderr, "place_bench: error: %s\n", e.what());
    return 2;
  }
}
