// dsmloop vocab train|info: trains a bag-of-words vocabulary from image folders or datasets with
// the system's corner + ORB extraction, and prints a vocabulary file's shape and provenance.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "commands.h"
#include "dsmloop/io/dataset.h"
#include "dsmloop/place/corners.h"
#include "dsmloop/place/vocabulary.h"
#include "dsmloop/util/error.h"
#include "dsmloop/util/progress.h"
#include "dsmloop/version.h"

namespace dsmloop::app {
namespace {

namespace fs = std::filesystem;

struct VocabTrainArgs {
  std::vector<std::string> inputs;
  std::string out;
  VocabularyOptions vocab;
  int max_images = 0;
  int step = 1;
  int orb_features = 500;
  bool quiet = false;
};

/// One training image: either a file or frame i of a dataset.
struct ImageSource {
  std::string file;
  size_t dataset = 0, frame = 0;
};

bool isImageFile(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ".png" || e == ".jpg" || e == ".jpeg" || e == ".pgm" || e == ".ppm";
}

std::vector<std::string> listImagesRecursive(const fs::path& dir) {
  std::vector<std::string> files;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, fs::directory_options::skip_permission_denied, ec), end;
       !ec && it != end; it.increment(ec))
    if (it->is_regular_file(ec) && isImageFile(it->path())) files.push_back(it->path().string());
  if (ec) throw InputError(dir.string(), "cannot list folder: " + ec.message());
  std::sort(files.begin(), files.end());
  return files;
}

std::string quoteArg(const std::string& s) {
  if (!s.empty() && s.find_first_of(" \t'\"\\$") == std::string::npos) return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

int runTrain(const VocabTrainArgs& a) {
  a.vocab.check();
  if (a.step < 1) throw InputError("option --step: must be >= 1");
  if (a.max_images < 0) throw InputError("option --max-images: must be >= 0");
  if (a.orb_features < 0) throw InputError("option --orb-features: must be >= 0");

  // Collect the images: datasets through openDataset, anything else as a (recursive) image folder.
  std::vector<std::unique_ptr<Dataset>> datasets;
  std::vector<ImageSource> sources;
  std::string inputs_text;
  for (const std::string& in : a.inputs) {
    std::error_code ec;
    std::vector<ImageSource> these;
    std::string kind;
    if (fs::is_regular_file(in, ec) && isImageFile(in)) {
      these.push_back({in, 0, 0});
      kind = "image";
    } else if (fs::is_directory(in, ec)) {
      std::unique_ptr<Dataset> ds;
      std::string dataset_error;
      try {
        ds = openDataset(in);
      } catch (const InputError& e) {
        dataset_error = e.what();
      }
      if (ds && ds->size() > 0) {
        kind = ds->format() + " dataset";
        for (size_t i = 0; i < ds->size(); ++i) these.push_back({"", datasets.size() + 1, i});
        datasets.push_back(std::move(ds));
      } else {
        for (const std::string& f : listImagesRecursive(in)) these.push_back({f, 0, 0});
        kind = "image folder";
        if (these.empty())
          throw InputError(in, "no images (*.png, *.jpg, *.pgm, *.ppm) and not a dataset" +
                                   (dataset_error.empty() ? std::string() : " (" + dataset_error + ")"));
      }
    } else {
      throw InputError(in, "no such image, folder or dataset");
    }
    std::vector<ImageSource> stepped;
    for (size_t i = 0; i < these.size(); i += static_cast<size_t>(a.step)) stepped.push_back(these[i]);
    inputs_text += fmt::format("  {} ({}, {} images, {} used)\n", in, kind, these.size(), stepped.size());
    sources.insert(sources.end(), stepped.begin(), stepped.end());
  }
  if (a.max_images > 0 && sources.size() > static_cast<size_t>(a.max_images)) {
    // Evenly spread over all inputs.
    std::vector<ImageSource> picked;
    for (int i = 0; i < a.max_images; ++i)
      picked.push_back(sources[static_cast<size_t>(i) * sources.size() / static_cast<size_t>(a.max_images)]);
    sources.swap(picked);
  }

  // Features: the system's grid corners plus multi-scale ORB features for density.
  CornerOptions corner_options;
  OrbFeatureOptions orb_options;
  orb_options.num_features = std::max(1, a.orb_features);
  std::vector<std::vector<OrbDescriptor>> images;
  size_t n_corners = 0, n_orb = 0, skipped = 0;
  {
    Progress progress("extracting features", sources.size(), !a.quiet);
    for (size_t i = 0; i < sources.size(); ++i) {
      const ImageSource& s = sources[i];
      cv::Mat grey;
      std::string name = s.file;
      try {
        if (s.dataset == 0) {
          grey = cv::imread(s.file, cv::IMREAD_GRAYSCALE);
          if (grey.empty()) throw InputError(s.file, "cannot read image");
        } else {
          const Dataset& ds = *datasets[s.dataset - 1];
          name = ds.frameName(s.frame);
          grey = ds.loadImage(s.frame);
        }
      } catch (const InputError& e) {
        spdlog::warn("skipping {}", e.what());
        ++skipped;
        continue;
      }
      std::vector<OrbDescriptor> d;
      for (const Corner& c : extractCorners(grey, corner_options).corners) d.push_back(c.descriptor);
      n_corners += d.size();  // the corners come first
      if (a.orb_features > 0)
        for (const Corner& c : extractOrbFeatures(grey, orb_options)) d.push_back(c.descriptor);
      images.push_back(std::move(d));
      progress.update(i + 1);
    }
    progress.finish();
  }
  size_t n_desc = 0;
  for (const auto& d : images) n_desc += d.size();
  n_orb = n_desc - n_corners;
  if (n_desc == 0) throw InputError("vocab train: no features found in " + std::to_string(sources.size()) + " images");
  spdlog::info("vocab train: {} images ({} skipped), {} descriptors ({} corners, {} ORB); training k={} L={}",
               images.size(), skipped, n_desc, n_corners, n_orb, a.vocab.k, a.vocab.L);

  Vocabulary voc;
  {
    Progress progress("training vocabulary", n_desc, !a.quiet);
    voc = Vocabulary::train(images, a.vocab, [&](size_t done, size_t) { progress.update(done); });
    progress.finish();
  }

  std::string cmdline = "dsmloop vocab train";
  for (const std::string& in : a.inputs) cmdline += " " + quoteArg(in);
  cmdline += fmt::format(" --out {} -k {} -L {} --seed {} --max-images {} --step {} --orb-features {}",
                         quoteArg(a.out), a.vocab.k, a.vocab.L, a.vocab.seed, a.max_images, a.step,
                         a.orb_features);
  voc.setProvenance(fmt::format(
      "command: {}\nprogram: dsmloop {}\ninputs:\n{}images: {} ({} skipped)\ndescriptors: {} ({} grid "
      "corners, {} multi-scale ORB)\nk: {}\nL: {}\nseed: {}\nmax_iterations: {}\n",
      cmdline, DSMLOOP_VERSION_STRING, inputs_text, images.size(), skipped, n_desc, n_corners, n_orb,
      a.vocab.k, a.vocab.L, a.vocab.seed, a.vocab.max_iterations));
  voc.save(a.out);
  std::printf("wrote %s: k=%d L=%d, %zu words, %zu nodes, from %zu images / %zu descriptors\n",
              a.out.c_str(), voc.k(), voc.L(), voc.numWords(), voc.numNodes(), images.size(), n_desc);
  return kExitOk;
}

int runInfo(const std::string& path) {
  const Vocabulary voc = Vocabulary::load(path);
  std::error_code ec;
  const auto bytes = fs::file_size(path, ec);
  size_t max_depth = 0;
  for (const auto& n : voc.nodes()) max_depth = std::max<size_t>(max_depth, n.depth);
  size_t zero_weight = 0;
  for (WordId w = 0; w < voc.numWords(); ++w) zero_weight += voc.wordWeight(w) == 0.f;
  std::printf("file: %s\nbytes: %llu\nk: %d\nL: %d\nwords: %zu\nnodes: %zu\ndeepest leaf: %zu\n"
              "zero-weight words: %zu\nprovenance:\n",
              path.c_str(), static_cast<unsigned long long>(ec ? 0 : bytes), voc.k(), voc.L(),
              voc.numWords(), voc.numNodes(), max_depth, zero_weight);
  std::string prov = voc.provenance();
  if (!prov.empty() && prov.back() != '\n') prov += '\n';
  std::string indented;
  size_t start = 0;
  while (start < prov.size()) {
    const size_t nl = prov.find('\n', start);
    indented += "  " + prov.substr(start, nl - start) + "\n";
    start = nl + 1;
  }
  std::fputs(indented.c_str(), stdout);
  return kExitOk;
}

const bool registered = registerCommand("vocab", [](CLI::App& root, int& exit_code) {
  CLI::App* cmd = root.add_subcommand("vocab", "Bag-of-words vocabulary: train one, or show a file's shape");
  cmd->require_subcommand(1);

  auto args = std::make_shared<VocabTrainArgs>();
  CLI::App* train = cmd->add_subcommand(
      "train",
      "Train a vocabulary (hierarchical k-majority tree over ORB descriptors, TF-IDF weights) from "
      "image folders (searched recursively for png/jpg/pgm/ppm) or datasets, with the system's grid "
      "corners plus multi-scale ORB features");
  train->add_option("inputs", args->inputs, "image folders, dataset folders or image files")->required();
  train->add_option("--out", args->out, "output vocabulary file (.dsmvoc)")->required();
  train->add_option("-k", args->vocab.k, "branching factor")->capture_default_str();
  train->add_option("-L", args->vocab.L, "depth (levels below the root)")->capture_default_str();
  train->add_option("--seed", args->vocab.seed, "RNG seed of the k-means++ seeding")->capture_default_str();
  train->add_option("--iterations", args->vocab.max_iterations, "k-medians iterations per node")
      ->capture_default_str();
  train->add_option("--max-images", args->max_images, "use at most N images, spread evenly (0: all)")
      ->capture_default_str();
  train->add_option("--step", args->step, "use every N-th image of each input")->capture_default_str();
  train->add_option("--orb-features", args->orb_features,
                    "multi-scale ORB features per image in addition to the corners (0: corners only)")
      ->capture_default_str();
  train->add_flag("--quiet", args->quiet, "no progress display");
  train->callback([args, &exit_code]() { exit_code = runTrain(*args); });

  auto info_path = std::make_shared<std::string>();
  CLI::App* info = cmd->add_subcommand("info", "Print a vocabulary file's shape and training provenance");
  info->add_option("file", *info_path, "vocabulary file")->required();
  info->callback([info_path, &exit_code]() { exit_code = runInfo(*info_path); });
});

}  // namespace
}  // namespace dsmloop::app
