// dsmloop bench render: the suite's synthetic sequences, each by a `dsmloop synth` child process.
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "dsmloop/bench/harness.h"
#include "dsmloop/bench/process.h"
#include "dsmloop/bench/suite.h"
#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

namespace {

std::string humanBytes(uintmax_t b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  double v = static_cast<double>(b);
  int u = 0;
  while (v >= 1024 && u < 4) v /= 1024, ++u;
  return fmt::format("{:.1f} {}", v, units[u]);
}

uintmax_t diskUse(const fs::path& dir) {
  uintmax_t total = 0;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
    if (it->is_regular_file(ec)) total += it->file_size(ec);
  return total;
}

std::string minutes(double s) { return s < 120 ? fmt::format("{:.0f} s", s) : fmt::format("{:.1f} min", s / 60); }

}  // namespace

int renderSuite(const SuiteSelection& sel) {
  SuiteVariables vars = defaultSuiteVariables(sel.source_dir);
  vars.root_override = sel.root;
  const Suite suite = loadSuite(findSuiteFile(sel.suite, sel.source_dir), vars);
  std::vector<SuiteSequence> todo;
  for (const SuiteSequence& q : selectSequences(suite, sel.only))
    if (!q.synth_yaml.empty()) todo.push_back(q);
  if (todo.empty()) {
    std::printf("%s: no sequence with a synth block to render\n", suite.name.c_str());
    return 0;
  }
  const std::string binary = sel.binary.empty() ? selfExecutable() : sel.binary;
  const auto t0 = std::chrono::steady_clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(); };
  size_t done = 0, failed = 0;
  for (const SuiteSequence& q : todo) {
    const fs::path dir(q.path), marker = dir / ".complete";
    if (fs::exists(marker)) {
      ++done;
      std::printf("[%zu/%zu] %s: already rendered (%s)\n", done, todo.size(), q.name.c_str(), q.path.c_str());
      continue;
    }
    const fs::path config = fs::temp_directory_path() / fmt::format("dsmloop_bench_{}_{}.yaml", ::getpid(), q.name);
    std::ofstream(config) << "# dsmloop bench render: " << suite.file << ", sequence " << q.name << "\n" << q.synth_yaml;
    std::error_code ec;
    fs::create_directories(dir, ec);
    std::printf("[%zu/%zu] %s: rendering into %s\n", done, todo.size(), q.name.c_str(), q.path.c_str());
    std::fflush(stdout);
    ProcessSpec spec;
    spec.argv = {binary, "synth", "--config", config.string(), "--out", q.path, "--force"};
    const ProcessResult p = runProcess(spec);
    fs::remove(config, ec);
    const bool ok = p.started && p.exit_code == 0;
    if (ok) std::ofstream(marker) << "rendered by dsmloop bench render from " << suite.file << "\n";
    ++done;
    failed += !ok;
    std::printf("[%zu/%zu] %s: %s in %s (elapsed %s)\n", done, todo.size(), q.name.c_str(),
                ok ? "rendered" : (p.started ? (p.signal ? "FAILED (" + signalName(p.signal) + ")" : fmt::format("FAILED (exit code {})", p.exit_code))
                                            : "FAILED (" + p.error + ")").c_str(),
                minutes(p.wall_s).c_str(), minutes(elapsed()).c_str());
    std::fflush(stdout);
  }
  uintmax_t bytes = 0;
  for (const SuiteSequence& q : suite.sequences) bytes += diskUse(q.path);
  std::printf("%s: %zu sequences rendered or present, %zu failed; disk use of the suite's %zu sequences: %s\n",
              suite.name.c_str(), done - failed, failed, suite.sequences.size(), humanBytes(bytes).c_str());
  return failed ? 1 : 0;
}

}  // namespace dsmloop::bench
