// The map service against one process per question, in the same run: `atnet serve LOG` asked
// 10,000 random pairs by 16 concurrent clients over HTTP (GET relative, one pair a request; and
// POST relative, 50 pairs a request), against `atnet query LOG A B --json`, one process per
// pair; the cost of adding an AT to the served map (POST ats, a motion from the newest frame,
// with and without a journal synced to disk) against the recursive estimator's own step for
// the same ATs in-process; the served process's memory.
//
// The per-process figure is the generous one: each process's wall time (run one after another),
// as if two ran at once on the two cores without slowing each other (throughput = 2 / time).
//
// usage: serve_bench [DATA_DIR] [--atnet PATH] [--logs 2d/M3500.g2o,2d/city10000.g2o]
//                    [--pairs N] [--clients N] [--processes N] [--additions N] [--json]
// Logs that are not there are skipped with a message.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/io/network_io.hpp"
#include "child_process.hpp"
// (last: through <resolv.h> it defines _res, a name Eigen's headers use)
#include <httplib.h>

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(p * v.size())) - (p > 0));
  return v[k];
}

// `atnet serve ARGS --port 0`, its port read from what it says on stderr.
struct Served {
  pid_t pid = -1;
  int port = 0;
  double ready_s = 0;
  std::string said;
  bool start(const std::vector<std::string>& args) {
    int fds[2];
    if (::pipe(fds) != 0) return false;
    const auto t0 = Clock::now();
    pid = ::fork();
    if (pid == 0) {
      ::dup2(fds[1], 2);
      ::close(fds[0]);
      ::close(fds[1]);
      std::vector<char*> c;
      for (const auto& a : args) c.push_back(const_cast<char*>(a.c_str()));
      c.push_back(nullptr);
      ::execv(c[0], c.data());
      _exit(127);
    }
    ::close(fds[1]);
    char buf[4096];
    for (;;) {
      const ssize_t n = ::read(fds[0], buf, sizeof buf);
      if (n <= 0) break;
      said.append(buf, static_cast<std::size_t>(n));
      const auto at = said.find("http://127.0.0.1:");
      if (at != std::string::npos && said.find('/', at + 17) != std::string::npos) {
        port = std::atoi(said.c_str() + at + 17);
        break;
      }
    }
    ready_s = seconds_since(t0);
    // (the rest of stderr is drained so the server never blocks on it)
    std::thread([fd = fds[0]] {
      char b[4096];
      while (::read(fd, b, sizeof b) > 0) {
      }
      ::close(fd);
    }).detach();
    return port > 0;
  }
  long status_kb(const char* key) const {
    std::ifstream in("/proc/" + std::to_string(pid) + "/status");
    for (std::string line; std::getline(in, line);)
      if (line.rfind(key, 0) == 0) return std::atol(line.c_str() + std::strlen(key));
    return -1;
  }
  void stop() {
    if (pid > 0) {
      ::kill(pid, SIGTERM);
      ::waitpid(pid, nullptr, 0);
      pid = -1;
    }
  }
  ~Served() { stop(); }
};

struct Load {
  double seconds = 0, pairs_per_s = 0, p50_ms = 0, p99_ms = 0, max_ms = 0;
  int failures = 0;
};

// `clients` threads, each its own connection, share `pairs` questions in requests of `batch`.
Load ask(int port, const std::string& map, const std::vector<std::pair<std::string, std::string>>& pairs,
         int clients, int batch) {
  std::atomic<std::size_t> next{0};
  std::atomic<int> failures{0};
  std::vector<std::vector<double>> lat(clients);
  const auto t0 = Clock::now();
  std::vector<std::thread> ts;
  for (int c = 0; c < clients; ++c) {
    ts.emplace_back([&, c] {
      httplib::Client cli("127.0.0.1", port);
      cli.set_keep_alive(true);
      cli.set_tcp_nodelay(true);  // (as curl and browsers do)
      cli.set_read_timeout(120, 0);
      for (;;) {
        const std::size_t k = next.fetch_add(batch);
        if (k >= pairs.size()) break;
        const std::size_t end = std::min(pairs.size(), k + batch);
        const auto r0 = Clock::now();
        std::string body = "[";
        for (std::size_t i = k; i < end; ++i)
          body += (i > k ? ",[\"" : "[\"") + pairs[i].first + "\",\"" + pairs[i].second + "\"]";
        body += "]";
        auto res = batch == 1 ? cli.Get("/maps/" + map + "/relative?from=" + pairs[k].first + "&to=" + pairs[k].second)
                              : cli.Post("/maps/" + map + "/relative", body, "application/json");
        if (!res || res->status != 200) ++failures;
        lat[c].push_back(1e3 * seconds_since(r0));
      }
    });
  }
  for (auto& t : ts) t.join();
  Load l;
  l.seconds = seconds_since(t0);
  l.pairs_per_s = pairs.size() / l.seconds;
  std::vector<double> all;
  for (auto& v : lat) all.insert(all.end(), v.begin(), v.end());
  l.p50_ms = percentile(all, 0.5), l.p99_ms = percentile(all, 0.99);
  l.max_ms = *std::max_element(all.begin(), all.end());
  l.failures = failures;
  return l;
}

struct Adding {
  double p50_ms = 0, p99_ms = 0, max_ms = 0;
  int failures = 0;
};

std::string motion_json(const std::string& from, const std::string& to, int dim) {
  if (dim == 2) {
    return "{\"from\":\"" + from + "\",\"to\":\"" + to +
           "\",\"mean\":[1,0,0.01],\"covariance\":[[0.0025,0,0],[0,0.0025,0],[0,0,0.0001]]}";
  }
  std::string cov = "[";
  for (int i = 0; i < 6; ++i) {
    cov += i ? ",[" : "[";
    for (int j = 0; j < 6; ++j) cov += std::string(j ? "," : "") + (i == j ? (i < 3 ? "0.0025" : "0.0001") : "0");
    cov += "]";
  }
  cov += "]";
  return "{\"from\":\"" + from + "\",\"to\":\"" + to + "\",\"mean\":[1,0,0,0,0,0.005,0.9999875],\"covariance\":" + cov + "}";
}

Adding add(int port, const std::string& map, const std::string& last, int n, int dim) {
  httplib::Client cli("127.0.0.1", port);
  cli.set_keep_alive(true);
  cli.set_tcp_nodelay(true);
  std::vector<double> lat;
  Adding a;
  std::string from = last;
  for (int k = 0; k < n; ++k) {
    const std::string to = "added" + std::to_string(k);
    const auto t0 = Clock::now();
    auto res = cli.Post("/maps/" + map + "/ats", motion_json(from, to, dim), "application/json");
    lat.push_back(1e3 * seconds_since(t0));
    if (!res || res->status != 200) ++a.failures;
    from = to;
  }
  a.p50_ms = percentile(lat, 0.5), a.p99_ms = percentile(lat, 0.99);
  a.max_ms = *std::max_element(lat.begin(), lat.end());
  return a;
}

// The recursive estimator's own step for the same motions, in-process, after the same replay.
template <class Pose>
Adding recursive_steps(const atnet::graph::Network<Pose>& net, const std::string& last, int n) {
  Adding a;
  auto map = atnet::graph::replay<Pose>(net);
  if (!map || !map->relinearise(100)) return a.failures = n, a;
  Pose step;
  typename Pose::Covariance C = Pose::Covariance::Zero();
  if constexpr (Pose::kDof == 3) {
    step = Pose(1, 0, 0.01);
    C.diagonal() << 0.0025, 0.0025, 0.0001;
  } else {
    step = Pose(Eigen::Vector3d(1, 0, 0), Eigen::Quaterniond(0.9999875, 0, 0, 0.005));
    C.diagonal() << 0.0025, 0.0025, 0.0025, 0.0001, 0.0001, 0.0001;
  }
  std::vector<double> lat;
  std::string from = last;
  for (int k = 0; k < n; ++k) {
    const std::string to = "added" + std::to_string(k);
    const auto t0 = Clock::now();
    auto r = map->add("a" + std::to_string(k), from, to, atnet::ApproxTransform<Pose>{step, C});
    // (and the answer a robot would ask next: the new frame's relation to the reference)
    auto f = atnet::graph::map_frame(map.value(), to);
    if (f) (void)map->relative(map->reference(), *f);
    lat.push_back(1e3 * seconds_since(t0));
    if (!r) ++a.failures;
    from = to;
  }
  a.p50_ms = percentile(lat, 0.5), a.p99_ms = percentile(lat, 0.99);
  a.max_ms = *std::max_element(lat.begin(), lat.end());
  return a;
}

struct Row {
  std::string log;
  int frames = 0, ats = 0;
  double ready_s = 0;
  Load single, batched;
  double process_s = 0, process_pairs_per_s = 0, process_peak_mb = 0;
  Adding served, journaled, in_process;
  double rss_mb = 0, peak_mb = 0;
  std::string skipped;
};

}  // namespace

int main(int argc, char** argv) {
  atnet::bench::start_spawner();  // (first: a child's peak memory counts its parent's at the fork)
  std::string dir = ATNET_SHARED_DATA_DIR, atnet = ATNET_BINARY;
  std::vector<std::string> logs = {"2d/M3500.g2o", "2d/city10000.g2o"};
  int n_pairs = 10000, clients = 16, processes = 40, additions = 1000;
  bool json = false;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    auto next = [&]() -> std::string { return k + 1 < argc ? argv[++k] : ""; };
    if (a == "--atnet") atnet = next();
    else if (a == "--logs") {
      logs.clear();
      std::stringstream ss(next());
      for (std::string s; std::getline(ss, s, ',');) logs.push_back(s);
    } else if (a == "--pairs") n_pairs = std::max(1, std::atoi(next().c_str()));
    else if (a == "--clients") clients = std::max(1, std::atoi(next().c_str()));
    else if (a == "--processes") processes = std::max(1, std::atoi(next().c_str()));
    else if (a == "--additions") additions = std::max(1, std::atoi(next().c_str()));
    else if (a == "--json") json = true;
    else dir = a;
  }
  std::vector<Row> rows;
  for (const auto& log : logs) {
    Row row;
    row.log = log;
    const std::string path = (fs::path(dir) / log).string();
    if (!fs::exists(path)) {
      std::fprintf(stderr, "serve_bench: %s not found: skipped (the shared data folder is absent?)\n", path.c_str());
      continue;
    }
    auto loaded = atnet::io::read_network(path);
    if (!loaded) {
      std::fprintf(stderr, "serve_bench: %s\n", loaded.error().message.c_str());
      continue;
    }
    std::vector<std::string> names;
    std::string last;
    int dim = 2;
    std::visit([&](const auto& l) {
      for (const auto& f : l.network.frames()) names.push_back(f.name);
      row.frames = l.network.frame_count(), row.ats = l.network.at_count();
      dim = l.network.kDimension;
    }, *loaded);
    std::mt19937 rng(7);
    std::vector<std::pair<std::string, std::string>> pairs;
    for (int k = 0; k < n_pairs; ++k) pairs.push_back({names[rng() % names.size()], names[rng() % names.size()]});
    const std::string map = fs::path(log).stem().string();
    std::fprintf(stderr, "serve_bench: %s: %d frames; serving\n", log.c_str(), row.frames);
    {
      Served s;
      if (!s.start({atnet, "serve", path, "--port", "0", "--threads", std::to_string(clients)})) {
        std::fprintf(stderr, "serve_bench: atnet serve did not start: %s\n", s.said.c_str());
        return 1;
      }
      row.ready_s = s.ready_s;
      ask(s.port, map, {pairs.begin(), pairs.begin() + std::min<std::size_t>(200, pairs.size())}, 2, 1);  // warm
      row.single = ask(s.port, map, pairs, clients, 1);
      row.batched = ask(s.port, map, pairs, clients, 50);
      row.rss_mb = s.status_kb("VmRSS:") / 1024.0;
      row.peak_mb = s.status_kb("VmHWM:") / 1024.0;
      std::fprintf(stderr, "serve_bench: %s: adding %d ATs\n", log.c_str(), additions);
      row.served = add(s.port, map, names.back(), additions, dim);
    }
    {
      const fs::path state = fs::temp_directory_path() / ("serve_bench_state_" + std::to_string(::getpid()));
      fs::remove_all(state);
      Served s;
      if (!s.start({atnet, "serve", path, "--port", "0", "--state", state.string()})) return 1;
      row.journaled = add(s.port, map, names.back(), additions, dim);
      s.stop();
      fs::remove_all(state);
    }
    std::visit([&](const auto& l) { row.in_process = recursive_steps(l.network, names.back(), additions); }, *loaded);
    std::fprintf(stderr, "serve_bench: %s: %d processes of atnet query\n", log.c_str(), processes);
    std::vector<double> times, peaks;
    for (int k = 0; k < processes; ++k) {
      const auto r = atnet::bench::run({atnet, "query", path, pairs[k].first, pairs[k].second, "--json"});
      if (r.status != 0) {
        std::fprintf(stderr, "serve_bench: atnet query failed: %s\n", r.output.c_str());
        return 1;
      }
      times.push_back(r.seconds);
      peaks.push_back(r.peak_kb / 1024.0);
    }
    row.process_s = atnet::bench::median(times);
    row.process_pairs_per_s = 2.0 / row.process_s;
    row.process_peak_mb = atnet::bench::median(peaks);
    rows.push_back(row);
  }
  if (json) {
    std::printf("[");
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const auto& r = rows[k];
      std::printf("%s{\"log\":\"%s\",\"frames\":%d,\"ats\":%d,\"ready_s\":%.4f,"
                  "\"get\":{\"pairs_per_s\":%.1f,\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"max_ms\":%.4f,\"failures\":%d},"
                  "\"post50\":{\"pairs_per_s\":%.1f,\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"failures\":%d},"
                  "\"process\":{\"seconds\":%.4f,\"pairs_per_s\":%.2f,\"peak_mb\":%.1f},"
                  "\"add\":{\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"max_ms\":%.4f},\"add_journaled\":{\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"max_ms\":%.4f},"
                  "\"step_in_process\":{\"p50_ms\":%.4f,\"p99_ms\":%.4f,\"max_ms\":%.4f},\"rss_mb\":%.1f,\"peak_mb\":%.1f}",
                  k ? "," : "", r.log.c_str(), r.frames, r.ats, r.ready_s, r.single.pairs_per_s, r.single.p50_ms,
                  r.single.p99_ms, r.single.max_ms, r.single.failures, r.batched.pairs_per_s, r.batched.p50_ms,
                  r.batched.p99_ms, r.batched.failures, r.process_s, r.process_pairs_per_s, r.process_peak_mb, r.served.p50_ms,
                  r.served.p99_ms, r.served.max_ms, r.journaled.p50_ms, r.journaled.p99_ms, r.journaled.max_ms,
                  r.in_process.p50_ms, r.in_process.p99_ms, r.in_process.max_ms, r.rss_mb, r.peak_mb);
    }
    std::printf("]\n");
    return 0;
  }
  std::printf("%d random pairs, %d clients; one `atnet query` process per pair (median of %d, as if two ran at once)\n\n",
              n_pairs, clients, processes);
  std::printf("| log | frames | served: ready s | GET pairs/s | p50 ms | p99 ms | max ms | POST×50 pairs/s | per process s | pairs/s | served / per process |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : rows) {
    std::printf("| %s | %d | %.3f | %.0f | %.3f | %.3f | %.2f | %.0f | %.3f | %.1f | %.0f× (POST×50: %.0f×) |\n",
                r.log.c_str(), r.frames, r.ready_s, r.single.pairs_per_s, r.single.p50_ms, r.single.p99_ms,
                r.single.max_ms, r.batched.pairs_per_s, r.process_s, r.process_pairs_per_s,
                r.single.pairs_per_s / r.process_pairs_per_s, r.batched.pairs_per_s / r.process_pairs_per_s);
  }
  std::printf("\nadding an AT (a motion from the newest frame), %d in a row, ms:\n\n", additions);
  std::printf("| log | served p50 | p99 | max | journaled (fdatasync) p50 | p99 | max | in-process step p50 | p99 | max | served memory: RSS MB | peak MB | one query process: peak MB |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : rows) {
    std::printf("| %s | %.3f | %.3f | %.2f | %.3f | %.3f | %.2f | %.3f | %.3f | %.2f | %.1f | %.1f | %.1f |\n", r.log.c_str(),
                r.served.p50_ms, r.served.p99_ms, r.served.max_ms, r.journaled.p50_ms, r.journaled.p99_ms,
                r.journaled.max_ms, r.in_process.p50_ms, r.in_process.p99_ms, r.in_process.max_ms, r.rss_mb, r.peak_mb,
                r.process_peak_mb);
  }
  for (const auto& r : rows) {
    if (r.single.failures || r.batched.failures || r.served.failures || r.journaled.failures)
      std::printf("\n%s: %d + %d failed queries, %d + %d failed additions\n", r.log.c_str(), r.single.failures,
                  r.batched.failures, r.served.failures, r.journaled.failures);
  }
  return 0;
}
