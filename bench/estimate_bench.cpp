// The estimator against the Ceres backend on the real logs in ../shared/data, single thread.
// Each (log, backend) runs in its own child process so that peak memory is its own. Prints, per
// log: frames, ATs, iterations, initial and final χ², solve time, time per iteration, the time to
// recover every frame's covariance next to one factorisation, a pair query, and peak memory —
// with the ratio to Ceres measured in the same run.
//
// usage: estimate_bench [DATA_DIR] [--logs a.g2o,b.g2o] [--max-iterations N]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "atnet/monte_carlo.hpp"
#include "atnet/ceres/ceres_backend.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/io/network_io.hpp"

namespace {

using namespace atnet;
using Clock = std::chrono::steady_clock;

struct Row {
  int frames = 0, ats = 0, iterations = 0;
  double chi2_initial = 0, chi2_final = 0, seconds = 0;
  double factorize = 0, all_covariances = 0, pair_query = 0;
  long peak_kb = 0;
  bool ok = false;
};

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

template <class Pose>
Row run(const graph::Network<Pose>& n, bool ceres, int max_iterations) {
  Row r;
  r.frames = n.frame_count();
  r.ats = n.at_count();
  graph::EstimateOptions o;
  o.max_iterations = max_iterations;
  if (!n.frame(0).initial) o.initialisation = graph::Initialisation::kChordal;
  const auto t0 = Clock::now();
  auto e = ceres ? ceres_backend::estimate(n, o) : graph::estimate(n, o);
  r.seconds = since(t0);
  if (!e) return r;
  r.ok = true;
  r.iterations = e->iterations;
  r.chi2_initial = e->chi2_initial;
  r.chi2_final = e->chi2_final;
  if (!ceres) {
    auto m = graph::Marginals<Pose>::compute(n, e.value());
    if (m) {
      // Pair queries off the pattern (before the inverse subset exists), averaged.
      Rng rng(1);
      const int q = 20;
      const auto tq = Clock::now();
      for (int k = 0; k < q; ++k) {
        const auto a = static_cast<graph::FrameId>(rng.uniform() * n.frame_count());
        const auto b = static_cast<graph::FrameId>(rng.uniform() * n.frame_count());
        (void)m->relative(a, b);
      }
      r.pair_query = since(tq) / q;
      m->all_covariances();
      r.factorize = m->timings().factorize;
      r.all_covariances = m->timings().inverse_subset;
    }
  }
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  r.peak_kb = u.ru_maxrss;
  return r;
}

Row run_in_child(const std::string& path, bool ceres, int max_iterations) {
  int fd[2];
  if (pipe(fd) != 0) return {};
  const pid_t pid = fork();
  if (pid == 0) {
    close(fd[0]);
    Row r;
    auto net = io::read_network(path);
    if (net)
      r = std::visit([&](const auto& l) { return run(l.network, ceres, max_iterations); },
                     net.value());
    if (write(fd[1], &r, sizeof r) != static_cast<ssize_t>(sizeof r)) _exit(1);
    _exit(0);
  }
  close(fd[1]);
  Row r;
  if (read(fd[0], &r, sizeof r) != static_cast<ssize_t>(sizeof r)) r = Row{};
  close(fd[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = ATNET_SHARED_DATA_DIR;
  std::vector<std::string> logs = {
      "2d/intel.g2o", "2d/M3500.g2o",      "2d/manhattanOlson3500.g2o", "2d/city10000.g2o",
      "2d/FR079.g2o", "3d/sphere2500.g2o", "3d/parking-garage.g2o",     "3d/torus3D.g2o"};
  int max_iterations = 100;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--logs" && i + 1 < argc) {
      logs.clear();
      std::stringstream ss(argv[++i]);
      for (std::string s; std::getline(ss, s, ',');) logs.push_back(s);
    } else if (a == "--max-iterations" && i + 1 < argc) {
      max_iterations = std::atoi(argv[++i]);
    } else {
      dir = a;
    }
  }
  if (!std::filesystem::exists(dir)) {
    std::fprintf(stderr, "estimate_bench: %s not found: nothing to measure\n", dir.c_str());
    return 0;
  }
  std::printf(
      "%-26s %6s %6s | %4s %12s %12s %8s %8s | %4s %12s %8s | %6s | %8s %8s %6s %8s | %7s %7s\n",
      "log", "frames", "ATs", "it", "chi2 start", "chi2 atnet", "s", "s/it", "it", "chi2 ceres",
      "s", "ceres/x", "factor", "allcov", "ratio", "pair ms", "MB", "MB cer");
  for (const auto& log : logs) {
    const std::string path = dir + "/" + log;
    if (!std::filesystem::exists(path)) continue;
    std::fprintf(stderr, "estimate_bench: %s ...\n", log.c_str());
    const Row a = run_in_child(path, false, max_iterations);
    const Row c = run_in_child(path, true, max_iterations);
    if (!a.ok || !c.ok) {
      std::printf("%-26s failed\n", log.c_str());
      continue;
    }
    std::printf(
        "%-26s %6d %6d | %4d %12.6g %12.6f %8.3f %8.4f | %4d %12.6f %8.3f | %6.2f | %8.4f %8.4f "
        "%6.2f %8.3f | %7.1f %7.1f\n",
        log.c_str(), a.frames, a.ats, a.iterations, a.chi2_initial, a.chi2_final, a.seconds,
        a.seconds / std::max(1, a.iterations), c.iterations, c.chi2_final, c.seconds,
        c.seconds / a.seconds, a.factorize, a.all_covariances,
        a.all_covariances / std::max(a.factorize, 1e-9), 1e3 * a.pair_query, a.peak_kb / 1024.0,
        c.peak_kb / 1024.0);
    std::fflush(stdout);
  }
  return 0;
}
