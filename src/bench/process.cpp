#include "dsmloop/bench/process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

namespace dsmloop::bench {

namespace {
using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
}  // namespace

ProcessResult runProcess(const ProcessSpec& spec) {
  ProcessResult r;
  if (spec.argv.empty()) {
    r.error = "no command";
    return r;
  }
  std::vector<char*> argv;
  for (const std::string& a : spec.argv) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  int out_fd = -1;
  if (!spec.output_path.empty()) {
    out_fd = ::open(spec.output_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (out_fd < 0) {
      r.error = spec.output_path + ": cannot open for writing: " + std::strerror(errno);
      return r;
    }
  }
  int pipe_fd[2];  // tells the parent whether exec failed
  if (::pipe2(pipe_fd, O_CLOEXEC) != 0) {
    r.error = std::string("pipe: ") + std::strerror(errno);
    if (out_fd >= 0) ::close(out_fd);
    return r;
  }
  const auto t0 = Clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) {
    r.error = std::string("fork: ") + std::strerror(errno);
    ::close(pipe_fd[0]), ::close(pipe_fd[1]);
    if (out_fd >= 0) ::close(out_fd);
    return r;
  }
  if (pid == 0) {
    if (spec.own_group) ::setpgid(0, 0);
    if (out_fd >= 0) ::dup2(out_fd, STDOUT_FILENO), ::dup2(out_fd, STDERR_FILENO);
    ::execvp(argv[0], argv.data());
    const int e = errno;
    (void)!::write(pipe_fd[1], &e, sizeof e);
    ::_exit(127);
  }
  if (spec.own_group) ::setpgid(pid, pid);  // no race with the kill below
  ::close(pipe_fd[1]);
  if (out_fd >= 0) ::close(out_fd);
  int exec_errno = 0;
  if (::read(pipe_fd[0], &exec_errno, sizeof exec_errno) == sizeof exec_errno) {
    ::close(pipe_fd[0]);
    ::waitpid(pid, nullptr, 0);
    r.error = spec.argv[0] + ": cannot execute: " + std::strerror(exec_errno);
    return r;
  }
  ::close(pipe_fd[0]);
  r.started = true;
  const auto kill_target = spec.own_group ? -pid : pid;
  auto last_poll = Clock::now();
  bool term_sent = false;
  Clock::time_point term_time;
  int status = 0;
  for (;;) {
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid) break;
    if (w < 0 && errno != EINTR) {
      r.error = std::string("waitpid: ") + std::strerror(errno);
      return r;
    }
    if (spec.timeout_s > 0 && !term_sent && secondsSince(t0) > spec.timeout_s) {
      r.timed_out = true, term_sent = true, term_time = Clock::now();
      ::kill(kill_target, SIGTERM);
    }
    if (spec.stop && *spec.stop && !term_sent) term_sent = true, term_time = Clock::now(), ::kill(kill_target, SIGTERM);
    if (term_sent && secondsSince(term_time) > 5) ::kill(kill_target, SIGKILL);
    if (spec.poll && secondsSince(last_poll) >= spec.poll_s) spec.poll(), last_poll = Clock::now();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (spec.own_group) ::kill(-pid, SIGKILL);  // leftovers of the group (ESRCH when none)
  r.wall_s = secondsSince(t0);
  if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  else if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  return r;
}

std::string captureOutput(const std::vector<std::string>& argv, double timeout_s) {
  char tmpl[] = "/tmp/dsmloop_capture_XXXXXX";
  const int fd = ::mkstemp(tmpl);
  if (fd < 0) return "";
  ::close(fd);
  ProcessSpec spec;
  spec.argv = argv;
  spec.output_path = tmpl;
  spec.timeout_s = timeout_s;
  spec.own_group = true;
  runProcess(spec);
  std::ifstream f(tmpl, std::ios::binary);
  std::string text{std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
  std::error_code ec;
  std::filesystem::remove(tmpl, ec);
  return text;
}

std::string shellQuote(const std::string& word) {
  if (!word.empty() && word.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-+=./:,@%") ==
                           std::string::npos)
    return word;
  std::string q = "'";
  for (char c : word) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string shellLine(const std::vector<std::string>& argv) {
  std::string s;
  for (const std::string& a : argv) s += (s.empty() ? "" : " ") + shellQuote(a);
  return s;
}

std::string signalName(int sig) {
  if (const char* abbrev = ::sigabbrev_np(sig)) return std::string("SIG") + abbrev;
  return "signal " + std::to_string(sig);
}

std::string selfExecutable() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("/proc/self/exe") : p.string();
}

}  // namespace dsmloop::bench
