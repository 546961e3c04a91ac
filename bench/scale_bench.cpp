// The reducer and `compare` on every real log, whole process: `atnet reduce FILE FIRST LAST`
// and `atnet compare FILE FIRST LAST --samples 0` between each log's first and last frames, with
// the wall time and peak resident memory of each, beside two yardsticks measured in the same
// run: `atnet info FILE` (reading the network alone: "the network's size" in memory) and, when a
// g2o binary is given, g2o's batch solve of the same file (Gauss-Newton, CHOLMOD, fixed-size
// blocks, from the file's poses and from its -guess, the faster of those reaching the lower χ²)
// — the peer's cost of the one solve that compare's global row also needs. Each command
// runs `--repeats` times (default 1), interleaved; the table gives medians and each process's
// exit status (0 is an answer; 1 an impossible computation, 2 bad input: the log is then not
// one these commands can answer for, and the row says so).
//
// usage: scale_bench [DATA_DIR] [--atnet PATH] [--g2o PATH] [--logs 2d/a.g2o,...] [--repeats N]
//                    [--json]
// Without --logs, every file under DATA_DIR/2d and DATA_DIR/3d that atnet reads. The g2o binary
// comes from --g2o or ATNET_G2O (built outside the project; LD_LIBRARY_PATH for its libraries);
// without one the g2o columns are empty. Without DATA_DIR the benchmark says so and exits 0.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "child_process.hpp"

namespace {

using atnet::bench::median;
using atnet::bench::Run;
using atnet::bench::run;

struct Measured {
  double seconds = NAN, mb = NAN;
  int status = -1;
};

struct Row {
  std::string log, failure;
  atnet::bench::LogFacts facts;
  Measured load, reduce, compare, g2o;
};

// Medians over the repeats; the status of the last run.
Measured summarise(const std::vector<Run>& runs) {
  Measured m;
  std::vector<double> s, mb;
  for (const Run& r : runs) {
    s.push_back(r.seconds);
    mb.push_back(r.peak_kb / 1024.0);
    m.status = r.status;
  }
  if (!runs.empty()) m.seconds = median(s), m.mb = median(mb);
  return m;
}

Row measure(const std::string& atnet, const std::string& g2o, const std::string& dir,
            const std::string& log, int repeats) {
  Row row;
  row.log = log;
  const std::string path = dir + "/" + log;
  row.facts = atnet::bench::read_log_facts(path);
  const atnet::bench::LogFacts& facts = row.facts;
  row.failure = facts.error;
  if (facts.frames < 2) {
    if (row.failure.empty()) row.failure = "fewer than two frames";
    return row;
  }
  const std::string solver = facts.dim == 2 ? "gn_fix3_2_cholmod" : "gn_fix6_3_cholmod";
  std::vector<Run> load, reduce, compare, peer[2];  // peer: from the file's poses, from -guess
  for (int k = 0; k < repeats; ++k) {
    std::fprintf(stderr, "scale_bench: %s: run %d of %d\n", log.c_str(), k + 1, repeats);
    load.push_back(run({atnet, "info", path}));
    reduce.push_back(run({atnet, "reduce", path, facts.first, facts.last}));
    compare.push_back(run({atnet, "compare", path, facts.first, facts.last, "--samples", "0"}));
    if (g2o.empty()) continue;
    for (int guess = 0; guess < 2; ++guess)
      peer[guess].push_back(run(atnet::bench::g2o_solve_args(g2o, solver, guess, path)));
  }
  row.load = summarise(load);
  row.reduce = summarise(reduce);
  row.compare = summarise(compare);
  // g2o at the better of its two starts: the faster of those that reach the lower χ².
  double chi2[2], best = INFINITY;
  for (int guess = 0; guess < 2; ++guess) {
    chi2[guess] = peer[guess].empty() || peer[guess].back().status != 0
                      ? NAN
                      : atnet::bench::g2o_chi2(peer[guess].back());
    if (chi2[guess] < best) best = chi2[guess];
  }
  for (int guess = 0; guess < 2; ++guess) {
    if (!(chi2[guess] <= best * (1 + 1e-6))) continue;  // (NaN: failed, or a format g2o can't read)
    const Measured m = summarise(peer[guess]);
    if (!(m.seconds >= row.g2o.seconds)) row.g2o = m;
  }
  // The first line of a failure's message, for the table.
  for (const auto* r : {&compare.back(), &reduce.back(), &load.back()}) {
    if (r->status == 0) continue;
    std::string line = r->output.substr(0, r->output.find('\n'));
    if (line.size() > 120) line = line.substr(0, 117) + "...";
    row.failure = line;
  }
  return row;
}

std::string fmt(double v, const char* f) {
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string num(double v) { return std::isfinite(v) ? std::to_string(v) : "null"; }

}  // namespace

int main(int argc, char** argv) {
  // First, while this process is small. A child running past 60 s is stopped (g2o's -i -1
  // from a poor start can iterate for ever); its row then shows its status.
  atnet::bench::start_spawner(60);
  atnet::bench::Options defaults;
  defaults.dir = ATNET_SHARED_DATA_DIR;
  defaults.atnet = ATNET_BINARY;
  const auto opt = atnet::bench::parse_options(argc, argv, defaults);
  const std::string& dir = opt.dir;
  const std::string& atnet = opt.atnet;
  std::string g2o = opt.g2o;
  std::vector<std::string> logs = opt.logs;
  const int repeats = opt.repeats;
  const bool json = opt.json;
  if (!std::filesystem::exists(dir)) {
    std::printf("scale_bench: %s not found: nothing to measure\n", dir.c_str());
    return 0;
  }
  if (!g2o.empty() && !std::filesystem::exists(g2o)) {
    std::fprintf(stderr, "scale_bench: no g2o at %s: its columns stay empty\n", g2o.c_str());
    g2o.clear();
  }
  if (logs.empty()) {
    for (const char* sub : {"2d", "3d"}) {
      const std::filesystem::path d = std::filesystem::path(dir) / sub;
      if (!std::filesystem::is_directory(d)) continue;
      std::vector<std::string> here;
      for (const auto& e : std::filesystem::directory_iterator(d))
        if (e.is_regular_file()) here.push_back(std::string(sub) + "/" + e.path().filename().string());
      std::sort(here.begin(), here.end());
      logs.insert(logs.end(), here.begin(), here.end());
    }
  }
  if (!json) {
    std::printf("%-36s %6s %6s | %7s | %7s %7s %5s | %7s %7s %5s | %7s %7s | %7s %7s | %s\n",
                "log", "frames", "ATs", "load MB", "red s", "red MB", "x load", "cmp s",
                "cmp MB", "x load", "g2o s", "g2o MB", "cmp/g2o", "MB/g2o", "exit (info reduce compare)");
  }
  std::vector<Row> rows;
  for (const auto& log : logs) {
    Row r = measure(atnet, g2o, dir, log, repeats);
    if (r.facts.frames < 2) {
      std::fprintf(stderr, "scale_bench: %s: not measured: %s\n", log.c_str(), r.failure.c_str());
      continue;
    }
    rows.push_back(r);
    if (json) continue;
    std::printf("%-36s %6d %6d | %7s | %7s %7s %5s | %7s %7s %5s | %7s %7s | %7s %7s | %d %d %d%s%s\n",
                r.log.c_str(), r.facts.frames, r.facts.ats, fmt(r.load.mb, "%.1f").c_str(),
                fmt(r.reduce.seconds, "%.2f").c_str(), fmt(r.reduce.mb, "%.1f").c_str(),
                fmt(r.reduce.mb / r.load.mb, "%.2f").c_str(),
                fmt(r.compare.seconds, "%.2f").c_str(), fmt(r.compare.mb, "%.1f").c_str(),
                fmt(r.compare.mb / r.load.mb, "%.2f").c_str(), fmt(r.g2o.seconds, "%.2f").c_str(),
                fmt(r.g2o.mb, "%.1f").c_str(), fmt(r.compare.seconds / r.g2o.seconds, "%.1f").c_str(),
                fmt(r.compare.mb / r.g2o.mb, "%.2f").c_str(), r.load.status, r.reduce.status,
                r.compare.status, r.failure.empty() ? "" : ": ", r.failure.c_str());
    std::fflush(stdout);
  }
  if (json) {
    std::printf("[");
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      auto m = [](const Measured& x) {
        return "{\"s\":" + num(x.seconds) + ",\"mb\":" + num(x.mb) +
               ",\"status\":" + std::to_string(x.status) + "}";
      };
      std::printf("%s\n {\"log\":\"%s\",\"frames\":%d,\"ats\":%d,\"first\":\"%s\",\"last\":\"%s\","
                  "\"load\":%s,\"reduce\":%s,\"compare\":%s,\"g2o\":%s}",
                  k ? "," : "", r.log.c_str(), r.facts.frames, r.facts.ats, r.facts.first.c_str(), r.facts.last.c_str(),
                  m(r.load).c_str(), m(r.reduce).c_str(), m(r.compare).c_str(), m(r.g2o).c_str());
    }
    std::printf("\n]\n");
  }
  return 0;
}
