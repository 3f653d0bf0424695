#pragma once
// Runs the built dsmloop program (DSMLOOP_BINARY) for the command-line tests.
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace dsmloop::testing {

struct CliResult {
  int code = -1;     ///< exit code (-1 when the program did not exit normally)
  std::string out;   ///< stdout (and stderr when merged)
  std::string err;   ///< stderr when not merged
};

inline std::string slurpFile(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

/// Runs `dsmloop ARGS`. With merge_stderr, stderr is appended to out; otherwise it is captured
/// separately (through a temporary file) in err.
inline CliResult runDsmloop(const std::string& args, bool merge_stderr = true) {
  static int counter = 0;
  const std::filesystem::path err_file =
      std::filesystem::temp_directory_path() /
      ("dsmloop_cli_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ".err");
  const std::string cmd = std::string(DSMLOOP_BINARY) + " " + args + (merge_stderr ? " 2>&1" : " 2>" + err_file.string());
  CliResult r;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (!merge_stderr) {
    r.err = slurpFile(err_file);
    std::filesystem::remove(err_file);
  }
  return r;
}

}  // namespace dsmloop::testing
