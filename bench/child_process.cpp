#include "child_process.hpp"

#include "atnet/io/network_io.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <variant>

extern char** environ;

namespace atnet::bench {
namespace {

struct Spawner {
  int to = -1, from = -1;
};
Spawner g_spawner;
double g_limit_seconds = 0;  // the spawner's copy, set before it forks

bool read_all(int fd, void* p, std::size_t n) {
  auto* c = static_cast<char*>(p);
  while (n > 0) {
    const ssize_t k = read(fd, c, n);
    if (k <= 0) return false;
    c += k, n -= static_cast<std::size_t>(k);
  }
  return true;
}

struct Reply {
  double seconds = 0;
  long peak_kb = 0;
  int status = -1;
};

[[noreturn]] void serve(int in, int out) {
  for (;;) {
    std::vector<std::string> fields;
    std::string cur;
    char ch = 0;
    while (read_all(in, &ch, 1)) {
      if (ch != 0) {
        cur += ch;
        continue;
      }
      if (cur.empty()) break;
      fields.push_back(cur);
      cur.clear();
    }
    if (fields.size() < 2) _exit(0);  // the benchmark is done (or gone)
    const int fd = open(fields[0].c_str(), O_WRONLY | O_TRUNC);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd, 1);
    posix_spawn_file_actions_adddup2(&fa, fd, 2);
    std::vector<char*> argv;
    for (std::size_t k = 1; k < fields.size(); ++k) argv.push_back(fields[k].data());
    argv.push_back(nullptr);
    Reply r;
    const auto t0 = std::chrono::steady_clock::now();
    pid_t pid = 0;
    if (fd >= 0 && posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ) == 0) {
      int status = 0;
      rusage u{};
      // Polled, so that a child past the time limit can be killed (g2o's -i -1 from a poor
      // start can iterate for ever).
      while (wait4(pid, &status, WNOHANG, &u) == 0) {
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (g_limit_seconds > 0 && s > g_limit_seconds) {
          kill(pid, SIGKILL);
          wait4(pid, &status, 0, &u);
          break;
        }
        usleep(2000);
      }
      r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      r.peak_kb = u.ru_maxrss;
      r.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    posix_spawn_file_actions_destroy(&fa);
    if (fd >= 0) close(fd);
    if (write(out, &r, sizeof r) != static_cast<ssize_t>(sizeof r)) _exit(1);
  }
}

}  // namespace

void start_spawner(double limit_seconds) {
  g_limit_seconds = limit_seconds;
  int down[2], up[2];
  if (pipe(down) != 0 || pipe(up) != 0) return;
  const pid_t pid = fork();
  if (pid == 0) {
    close(down[1]);
    close(up[0]);
    serve(down[0], up[1]);
  }
  close(down[0]);
  close(up[1]);
  if (pid > 0) g_spawner = {down[1], up[0]};
}

// One child process; its wall time, peak memory and output.
Run run(const std::vector<std::string>& args) {
  Run r;
  char out_name[] = "/tmp/atnet_bench.XXXXXX";
  const int fd = mkstemp(out_name);
  if (fd < 0 || g_spawner.to < 0) return r;
  close(fd);
  std::string request = std::string(out_name) + '\0';
  for (const auto& a : args) request += a + '\0';
  request += '\0';
  Reply reply;
  if (write(g_spawner.to, request.data(), request.size()) ==
          static_cast<ssize_t>(request.size()) &&
      read_all(g_spawner.from, &reply, sizeof reply)) {
    r.seconds = reply.seconds;
    r.peak_kb = reply.peak_kb;
    r.status = reply.status;
  }
  std::ifstream in(out_name);
  std::stringstream ss;
  ss << in.rdbuf();
  r.output = ss.str();
  std::remove(out_name);
  return r;
}

LogFacts read_log_facts(const std::string& path) {
  LogFacts f;
  auto net = atnet::io::read_network(path);
  if (!net) {
    f.error = net.error().message;
    return f;
  }
  std::visit(
      [&](const auto& l) {
        f.dim = l.report.dimension;
        f.frames = l.network.frame_count();
        f.ats = l.network.at_count();
        if (f.frames > 0) {
          f.first = l.network.frame(0).name;
          f.last = l.network.frame(f.frames - 1).name;
        }
      },
      net.value());
  return f;
}

Options parse_options(int argc, char** argv, Options o) {
  if (const char* g = std::getenv("ATNET_G2O")) o.g2o = g;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--g2o" && i + 1 < argc) {
      o.g2o = argv[++i];
    } else if (a == "--atnet" && i + 1 < argc) {
      o.atnet = argv[++i];
    } else if (a == "--repeats" && i + 1 < argc) {
      o.repeats = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--json") {
      o.json = true;
    } else if (a == "--logs" && i + 1 < argc) {
      o.logs.clear();
      std::stringstream ss(argv[++i]);
      for (std::string l; std::getline(ss, l, ',');) o.logs.push_back(l);
    } else {
      o.dir = a;
    }
  }
  return o;
}

std::vector<std::string> g2o_solve_args(const std::string& g2o, const std::string& solver,
                                        bool guess, const std::string& path) {
  std::vector<std::string> a = {g2o, "-v", "-i", "-1", "-solver", solver};
  if (guess) a.push_back("-guess");
  a.push_back(path);
  return a;
}

double g2o_chi2(const Run& r) {
  const double v = last_number_after(r.output, "chi2=");
  return std::isnan(v) ? last_number_after(r.output, "Initial chi2 =") : v;
}

// The last number after `key` in the text (NaN if none).
double last_number_after(const std::string& text, const std::string& key) {
  double v = std::numeric_limits<double>::quiet_NaN();
  for (std::size_t at = text.find(key); at != std::string::npos;
       at = text.find(key, at + key.size())) {
    const char* s = text.c_str() + at + key.size();
    while (*s == ' ') ++s;
    char* end = nullptr;
    const double x = std::strtod(s, &end);
    if (end != s) v = x;
  }
  return v;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string t; std::getline(ss, t, ',');)
    if (!t.empty()) out.push_back(t);
  return out;
}

}  // namespace atnet::bench
