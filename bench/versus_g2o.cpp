// Batch solving against g2o, side by side, whole process: `atnet solve FILE` with default
// options against g2o's command line at its best on the same log — Gauss-Newton with CSparse or
// CHOLMOD (fixed-size blocks), from the file's start or from its spanning-tree guess (-guess),
// stopping at a gain of 1e-6 (-i -1); of those, the fastest that reaches g2o's lowest χ² (1e-6
// relative). Each of the two runs `--repeats` times (default 3), interleaved; the table gives
// medians of the wall time and of the peak resident memory, the ratio g2o / atnet (above 1:
// atnet is faster) and whether atnet's χ² is no higher than g2o's (1e-6 relative).
//
// In 3-D, g2o turns a measurement's quaternion into a rotation matrix without normalising it,
// so on logs whose quaternions are stored to six digits (parking-garage, sphere2500, torus3D)
// its cost differs from the one atnet minimises (unit quaternions) by a few parts per million.
// The column "g2o unit q" is g2o's χ² on the same log rewritten with unit quaternions (atnet's
// reading of it at full precision): the like-for-like figure, and the one "chi2" is judged by.
//
// usage: versus_g2o [DATA_DIR] [--g2o PATH] [--atnet PATH] [--logs a.g2o,b.g2o] [--repeats N]
//                   [--json]
// The g2o binary comes from --g2o or the environment variable ATNET_G2O (built outside the
// project; its libraries found through LD_LIBRARY_PATH); without one the benchmark says so and
// exits 0.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "atnet/io/network_io.hpp"
#include "child_process.hpp"

namespace {

using atnet::bench::g2o_chi2;
using atnet::bench::last_number_after;
using atnet::bench::median;
using atnet::bench::Run;
using atnet::bench::run;

struct G2oConfig {
  std::string solver;
  bool guess = false;
  std::string name() const { return solver + (guess ? " -guess" : ""); }
};

struct Row {
  std::string log, g2o_config;
  int frames = 0, ats = 0;
  double atnet_s = 0, g2o_s = 0, atnet_chi2 = 0, g2o_chi2 = 0, atnet_mb = 0, g2o_mb = 0;
  double g2o_unit_chi2 = std::numeric_limits<double>::quiet_NaN();  // 3-D: unit quaternions
  double reference_chi2() const { return std::isnan(g2o_unit_chi2) ? g2o_chi2 : g2o_unit_chi2; }
  bool ok = false;
  std::string failure;
};

std::vector<std::string> g2o_args(const std::string& g2o, const G2oConfig& c,
                                  const std::string& path) {
  return atnet::bench::g2o_solve_args(g2o, c.solver, c.guess, path);
}


Row measure(const std::string& atnet, const std::string& g2o, const std::string& dir,
            const std::string& log, int repeats) {
  Row row;
  row.log = log;
  const std::string path = dir + "/" + log;
  const atnet::bench::LogFacts facts = atnet::bench::read_log_facts(path);
  if (!facts.error.empty()) {
    row.failure = facts.error;
    return row;
  }
  const int dim = facts.dim;
  row.frames = facts.frames;
  row.ats = facts.ats;
  // atnet's own χ² at full precision (untimed), then g2o's four configurations once each.
  const Run report = run({atnet, "solve", path, "--json"});
  row.atnet_chi2 = last_number_after(report.output, "\"chi2_final\":");
  const std::string blocks = dim == 2 ? "3_2" : "6_3";
  std::vector<std::pair<G2oConfig, Run>> probes;
  double best = std::numeric_limits<double>::infinity();
  for (const std::string lib : {"csparse", "cholmod"}) {
    for (bool guess : {false, true}) {
      G2oConfig c{"gn_fix" + blocks + "_" + lib, guess};
      std::fprintf(stderr, "versus_g2o: %s: probing g2o %s\n", log.c_str(), c.name().c_str());
      Run r = run(g2o_args(g2o, c, path));
      if (r.status != 0) continue;
      best = std::min(best, g2o_chi2(r));
      probes.push_back({c, std::move(r)});
    }
  }
  if (probes.empty()) {
    row.failure = "g2o failed on every configuration";
    return row;
  }
  const G2oConfig* chosen = nullptr;
  double fastest = std::numeric_limits<double>::infinity();
  for (const auto& [c, r] : probes) {
    if (g2o_chi2(r) <= best * (1 + 1e-6) && r.seconds < fastest) {
      fastest = r.seconds;
      chosen = &c;
    }
  }
  row.g2o_config = chosen->name();
  std::vector<double> at, gt, am, gm, gchi;
  for (int k = 0; k < repeats; ++k) {
    std::fprintf(stderr, "versus_g2o: %s: run %d of %d\n", log.c_str(), k + 1, repeats);
    const Run a = run({atnet, "solve", path});
    const Run g = run(g2o_args(g2o, *chosen, path));
    if (a.status != 0 && a.status != 1) {
      row.failure = "atnet exited " + std::to_string(a.status) + ": " + a.output;
      return row;
    }
    at.push_back(a.seconds);
    am.push_back(a.peak_kb / 1024.0);
    gt.push_back(g.seconds);
    gm.push_back(g.peak_kb / 1024.0);
    gchi.push_back(g2o_chi2(g));
  }
  if (dim == 3) {
    // The same log with unit quaternions, every number at full precision.
    auto net = atnet::io::read_network(path);
    auto text = net ? atnet::io::write_network(
                          std::get<atnet::io::Loaded<atnet::Pose3>>(net.value()).network,
                          atnet::io::Format::kG2o)
                    : atnet::Expected<std::string>(net.error());
    char name[] = "/tmp/versus_g2o_unit.XXXXXX";
    const int fd = mkstemp(name);
    if (text && fd >= 0) {
      std::ofstream(name) << text.value();
      close(fd);
      const Run u = run(g2o_args(g2o, *chosen, name));
      if (u.status == 0) row.g2o_unit_chi2 = g2o_chi2(u);
      std::remove(name);
    }
  }
  row.atnet_s = median(at);
  row.g2o_s = median(gt);
  row.atnet_mb = median(am);
  row.g2o_mb = median(gm);
  row.g2o_chi2 = median(gchi);
  row.ok = true;
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  atnet::bench::start_spawner();  // first, while this process is small
  atnet::bench::Options defaults;
  defaults.dir = ATNET_SHARED_DATA_DIR;
  defaults.atnet = ATNET_BINARY;
  defaults.logs = {"2d/intel.g2o",      "2d/M3500.g2o",          "2d/manhattanOlson3500.g2o",
                   "2d/FR079.g2o",      "2d/city10000.g2o",      "2d/MIT.g2o",
                   "3d/sphere2500.g2o", "3d/parking-garage.g2o", "3d/torus3D.g2o"};
  defaults.repeats = 3;
  const auto opt = atnet::bench::parse_options(argc, argv, defaults);
  const std::string& dir = opt.dir;
  const std::string& atnet = opt.atnet;
  const std::string& g2o = opt.g2o;
  const std::vector<std::string>& logs = opt.logs;
  const int repeats = opt.repeats;
  const bool json = opt.json;
  if (g2o.empty() || !std::filesystem::exists(g2o)) {
    std::printf("versus_g2o: no g2o binary (set ATNET_G2O or pass --g2o PATH): skipping\n");
    return 0;
  }
  if (!std::filesystem::exists(dir)) {
    std::printf("versus_g2o: %s not found: nothing to measure\n", dir.c_str());
    return 0;
  }
  std::vector<Row> rows;
  if (!json)
    std::printf("%-26s %6s %6s | %8s %8s %7s | %14s %14s %14s %5s | %7s %7s %4s | %s\n", "log",
                "frames", "ATs", "atnet s", "g2o s", "g2o/at", "chi2 atnet", "chi2 g2o",
                "g2o unit q", "chi2", "MB at", "MB g2o", "mem", "g2o configuration");
  for (const auto& log : logs) {
    if (!std::filesystem::exists(dir + "/" + log)) {
      std::fprintf(stderr, "versus_g2o: %s/%s not found: skipped\n", dir.c_str(), log.c_str());
      continue;
    }
    Row r = measure(atnet, g2o, dir, log, repeats);
    rows.push_back(r);
    if (json) continue;
    if (!r.ok) {
      std::printf("%-26s failed: %s\n", log.c_str(), r.failure.c_str());
      continue;
    }
    char unit[32] = "-";
    if (!std::isnan(r.g2o_unit_chi2)) std::snprintf(unit, sizeof unit, "%.6f", r.g2o_unit_chi2);
    std::printf(
        "%-26s %6d %6d | %8.3f %8.3f %7.2f | %14.6f %14.6f %14s %5s | %7.1f %7.1f %4s | %s\n",
        log.c_str(), r.frames, r.ats, r.atnet_s, r.g2o_s, r.g2o_s / r.atnet_s, r.atnet_chi2,
        r.g2o_chi2, unit, r.atnet_chi2 <= r.reference_chi2() * (1 + 1e-6) ? "ok" : "HIGH",
        r.atnet_mb, r.g2o_mb, r.atnet_mb <= r.g2o_mb ? "ok" : "MORE", r.g2o_config.c_str());
    std::fflush(stdout);
  }
  if (json) {
    auto num = [](double v) {  // JSON has no NaN
      return std::isfinite(v) ? std::to_string(v) : std::string("null");
    };
    std::printf("[");
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      std::printf(
          "%s\n {\"log\":\"%s\",\"ok\":%s,\"frames\":%d,\"ats\":%d,\"atnet_s\":%.6f,\"g2o_s\":%.6f,"
          "\"ratio\":%.4f,\"chi2_atnet\":%s,\"chi2_g2o\":%s,\"chi2_g2o_unit_q\":%s,\"atnet_mb\":%.1f,\"g2o_mb\":%.1f,"
          "\"g2o_configuration\":\"%s\"}",
          k ? "," : "", r.log.c_str(), r.ok ? "true" : "false", r.frames, r.ats, r.atnet_s,
          r.g2o_s, r.ok ? r.g2o_s / r.atnet_s : 0.0, num(r.atnet_chi2).c_str(),
          num(r.g2o_chi2).c_str(), num(r.g2o_unit_chi2).c_str(), r.atnet_mb, r.g2o_mb,
          r.g2o_config.c_str());
    }
    std::printf("\n]\n");
  }
  return 0;
}
