// The recursive estimator on the real logs in ../shared/data, processed AT by AT in log order,
// with a query of the newest frame relative to the first after every step (the robot's
// question). Prints per log: total time, time per step (median, 99th percentile, worst),
// re-linearisations and reorders on the way, the final re-linearisation, and the final χ² next
// to a batch solve of the same log measured in the same run (its time is the peer ratio).
//
// With GTSAM's iSAM2 (--isam2 PATH, or the environment variable ATNET_ISAM2: the program of
// bench/peers/gtsam_isam2.cpp, built outside the project), the same logs go through iSAM2 in the
// same run, frame by frame with a marginal query of the newest pose after every update, and a
// second table sets them side by side: the whole log, the χ² at the last step (the file's ATs at
// each one's estimate then, in g2o's definition, computed here for both) and iSAM2's after one
// more re-linearising update, the step latency (one AT: an update and the query), and iSAM2's
// peak memory. Without one it says so.
//
// usage: recursive_bench [DATA_DIR] [--logs a.g2o,b.g2o] [--threshold T] [--interval N]
//                        [--max-relinearisations N] [--reorder-fill-ratio R] [--json]
//                        [--aside-nonzeros N] [--aside-wait MS] [--slowest N]
//                        [--isam2 PATH] [--isam2-threshold T] [--order file|frame]
// --order frame: every AT where its later frame comes (a loop closure when the robot reaches its
// newer end; frames numbered along the trajectory, as in the standard g2o logs, which list most
// loop closures after all the odometry), for both estimators; default: the file's order.
// --json prints a JSON list instead, one object per log: log, frames, ats, online_s, batch_s,
// chi2_online, chi2_final, chi2_batch, step_median_ms, step_p99_ms, step_max_ms,
// relinearisations (and reorders, final_relinearisation_s, final_iterations, peak_mb), and with
// iSAM2 an
// "isam2" object: seconds, chi2_last_step, chi2_settled, step_median_ms, step_p99_ms,
// step_max_ms, peak_mb. atnet's peak_mb is the replay alone (with its queries) in a child
// process, as iSAM2's driver is measured. --slowest N lists each log's N slowest steps and what
// they did; --aside-nonzeros N and --aside-wait MS set RecursiveOptions::refactor_aside_nonzeros
// (−1: never aside) and refactor_aside_wait_ms. --isam2-threshold is iSAM2's relinearize
// threshold (default 0.1, its setting in #29; atnet's --threshold does not set it: the two
// thresholds mean different things, atnet's triggering a re-linearisation, iSAM2's choosing the
// variables of each).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/io/network_io.hpp"
#include "child_process.hpp"

namespace {

using namespace atnet;
using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  return v[k];
}

struct Result {
  std::string log;
  int frames = 0, ats = 0, relinearisations = 0, reorders = 0, final_iterations = -1;
  double online_s = 0, batch_s = 0, final_s = 0, chi2_online = 0, chi2_final = 0, chi2_batch = -1;
  double step_median_ms = 0, step_p99_ms = 0, step_max_ms = 0;
  graph::RecursiveStatistics stats;
  double query_s = 0;
  long peak_kb = 0;  // the replay alone in a child process (with the peer: its peak beside iSAM2's)
  // The slowest steps (--slowest N): milliseconds, the AT's place in the order, what it did.
  struct Slow {
    double ms;
    int at;
    graph::StepReport report;
  };
  std::vector<Slow> slowest;
  double slow_s = 0, slow_solve_s = 0, slow_modify_s = 0;  // their time, and where it went
  std::string error;
};

int slowest_wanted = 0;

// iSAM2 on the same log (bench/peers/gtsam_isam2.cpp), as a child process.
struct Isam2 {
  double seconds = 0, step_median_ms = 0, step_p99_ms = 0, step_max_ms = 0, chi2 = -1;
  double chi2_settled = -1;  ///< after one more update that re-linearises (not in its time)
  long peak_kb = 0;
  std::string error;
};

template <class Pose>
Result run(const std::string& name, const graph::Network<Pose>& net,
           const graph::RecursiveOptions& o, bool with_batch = true) {
  Result out;
  out.log = name;
  out.frames = net.frame_count();
  out.ats = net.at_count();
  std::vector<double> steps;
  steps.reserve(net.at_count());
  double query_sink = 0.0;
  auto last = Clock::now();
  const auto t0 = last;
  // (--slowest: each step's report and its solves' and modifications' time)
  std::vector<graph::StepReport> reports;
  std::vector<double> step_solve, step_modify;
  double solve_before = 0, modify_before = 0;
  auto rec = graph::replay<Pose>(
      net, o,
      [&](graph::AtId, const graph::StepReport& rep, const graph::RecursiveEstimator<Pose>& r) {
        const graph::FrameId newest = r.network().frame_count() - 1;
        const auto tq = Clock::now();
        auto q = r.relative(r.reference(), newest);
        out.query_s += since(tq);
        if (q) query_sink += q->cov.trace();
        const auto now = Clock::now();
        steps.push_back(std::chrono::duration<double>(now - last).count());
        if (slowest_wanted > 0) {
          reports.push_back(rep);
          const auto st = r.statistics();
          step_solve.push_back(st.seconds_solve - solve_before);
          step_modify.push_back(st.seconds_modify - modify_before);
          solve_before = st.seconds_solve;
          modify_before = st.seconds_modify;
        }
        last = now;
      });
  out.online_s = since(t0);
  if (!rec) {
    out.error = rec.error().message;
    return out;
  }
  out.chi2_online = rec->chi2();
  if (!with_batch) return out;
  const auto t1 = Clock::now();
  auto fin = rec->relinearise();
  out.final_s = since(t1);
  out.final_iterations = fin ? fin.value() : -1;
  out.chi2_final = rec->chi2();
  const auto t2 = Clock::now();
  graph::EstimateOptions bo;
  auto batch = graph::estimate(net, bo);
  out.batch_s = since(t2);
  if (batch) out.chi2_batch = batch->chi2_final;
  out.stats = rec->statistics();
  out.relinearisations = out.stats.relinearisations;
  out.reorders = out.stats.reorders;
  out.step_median_ms = 1e3 * percentile(steps, 0.5);
  out.step_p99_ms = 1e3 * percentile(steps, 0.99);
  out.step_max_ms = steps.empty() ? 0.0 : 1e3 * *std::max_element(steps.begin(), steps.end());
  if (slowest_wanted > 0 && reports.size() == steps.size()) {
    std::vector<int> idx(steps.size());
    for (std::size_t k = 0; k < idx.size(); ++k) idx[k] = static_cast<int>(k);
    const std::size_t n = std::min<std::size_t>(slowest_wanted, idx.size());
    std::partial_sort(idx.begin(), idx.begin() + n, idx.end(),
                      [&](int a, int b) { return steps[a] > steps[b]; });
    for (std::size_t k = 0; k < n; ++k)
      out.slowest.push_back({1e3 * steps[idx[k]], idx[k], reports[idx[k]]});
    for (std::size_t k = 0; k < n; ++k) {
      out.slow_s += steps[idx[k]];
      out.slow_solve_s += step_solve[idx[k]];
      out.slow_modify_s += step_modify[idx[k]];
    }
  }
  if (query_sink < 0) std::printf("(unreachable)\n");
  return out;
}

void print_row(const Result& r) {
  if (!r.error.empty()) {
    std::printf("| %s | failed: %s |\n", r.log.c_str(), r.error.c_str());
    return;
  }
  std::printf(
      "| %s | %d | %d | %.3f | %.3f | %.3f | %.2f | %d | %d | %.6g | %.3f (%d) | %.6f | %.6f | "
      "%.2e | %.3f | %.2f |\n",
      r.log.c_str(), r.frames, r.ats, r.online_s, r.step_median_ms, r.step_p99_ms, r.step_max_ms,
      r.relinearisations, r.reorders, r.chi2_online, r.final_s, r.final_iterations, r.chi2_final,
      r.chi2_batch, std::abs(r.chi2_final - r.chi2_batch) / r.chi2_batch, r.batch_s,
      r.online_s / r.batch_s);
  std::printf(
      "|   | time split: refactor %.3f s, modify %.3f s, solve %.3f s, queries %.3f s; aside (second "
      "thread) %.3f s; factor %.0f nonzeros; %d of the re-linearisations of part of the map |\n",
      r.stats.seconds_refactor, r.stats.seconds_modify, r.stats.seconds_solve, r.query_s,
      r.stats.seconds_aside, r.stats.factor_nonzeros, r.stats.partial_relinearisations);
  if (!r.slowest.empty())
    std::printf("|   | the %zu slowest steps: %.3f s, of which solves %.3f s, modifications %.3f s |\n",
                r.slowest.size(), r.slow_s, r.slow_solve_s, r.slow_modify_s);
  for (std::size_t k = 0; k < r.slowest.size() && k < 12; ++k) {
    const auto& w = r.slowest[k];
    const char* adopted = w.report.adopted == graph::AdoptedFactor::kRelinearised ? ", adopted a re-linearisation"
                          : w.report.adopted == graph::AdoptedFactor::kReordered ? ", adopted a reordering"
                                                                                 : "";
    std::printf("|   | slow step: %.3f ms at AT %d (%s, %d re-linearisations%s%s) |\n", w.ms, w.at,
                w.report.kind == graph::StepKind::kMotion ? "motion" : "measurement",
                w.report.relinearisations, w.report.reordered ? ", reordered" : "", adopted);
  }
}

std::string json_of(const Result& r) {
  char buf[1024];
  if (!r.error.empty()) {
    std::string e;
    for (char c : r.error) e += (c == '"' || c == '\\') ? std::string("\\") + c : std::string(1, c);
    return "{\"log\": \"" + r.log + "\", \"error\": \"" + e + "\"}";
  }
  std::snprintf(buf, sizeof buf,
                "{\"log\": \"%s\", \"frames\": %d, \"ats\": %d, \"online_s\": %.6f, "
                "\"batch_s\": %.6f, \"chi2_online\": %.9g, \"chi2_final\": %.12g, "
                "\"chi2_batch\": %.12g, \"step_median_ms\": %.6f, \"step_p99_ms\": %.6f, "
                "\"step_max_ms\": %.6f, \"relinearisations\": %d, \"reorders\": %d, "
                "\"final_relinearisation_s\": %.6f, \"final_iterations\": %d, \"peak_mb\": %.1f}",
                r.log.c_str(), r.frames, r.ats, r.online_s, r.batch_s, r.chi2_online,
                r.chi2_final, r.chi2_batch, r.step_median_ms, r.step_p99_ms, r.step_max_ms,
                r.relinearisations, r.reorders, r.final_s, r.final_iterations,
                r.peak_kb / 1024.0);
  return buf;
}

// iSAM2 on `path`: the driver's figures, and the χ² of the log's ATs at its final estimate
// (its written poses read back, frames matched by name).
template <class Pose>
Isam2 run_isam2(const std::string& driver, const std::string& path, const graph::Network<Pose>& net,
                double threshold, bool frame_order) {
  Isam2 out;
  const std::string written =
      (std::filesystem::temp_directory_path() / ("atnet_isam2_" + std::to_string(::getpid()) + ".poses"))
          .string();
  char t[32];
  std::snprintf(t, sizeof t, "%g", threshold);
  const bench::Run r = bench::run(
      {driver, path, written, "--threshold", t, "--order", frame_order ? "frame" : "file"});
  if (r.status != 0) {
    out.error = "exit " + std::to_string(r.status);
    return out;
  }
  out.seconds = bench::last_number_after(r.output, "isam2_seconds");
  out.step_median_ms = bench::last_number_after(r.output, "step_median_ms");
  out.step_p99_ms = bench::last_number_after(r.output, "step_p99_ms");
  out.step_max_ms = bench::last_number_after(r.output, "step_max_ms");
  out.peak_kb = r.peak_kb;
  auto chi2_of = [&](const std::string& file, double& chi2) {
    // The driver's poses, one per line: ID and the pose's numbers (x y θ; x y z qx qy qz qw).
    std::ifstream in(file);
    std::map<std::string, Pose> by_name;
    for (std::string line; std::getline(in, line);) {
      std::istringstream ls(line);
      std::string id;
      double v[7] = {0, 0, 0, 0, 0, 0, 1};
      ls >> id;
      for (int k = 0; k < (Pose::kDof == 3 ? 3 : 7); ++k) ls >> v[k];
      if constexpr (Pose::kDof == 3) {
        by_name[id] = Pose(v[0], v[1], v[2]);
      } else {
        by_name[id] = Pose(Eigen::Vector3d(v[0], v[1], v[2]),
                           Eigen::Quaterniond(v[6], v[3], v[4], v[5]).normalized());
      }
    }
    std::filesystem::remove(file);
    std::vector<Pose> poses(net.frame_count());
    for (int f = 0; f < net.frame_count(); ++f) {
      auto it = by_name.find(net.frame(f).name);
      if (it == by_name.end()) {
        out.error = "frame " + net.frame(f).name + " not in iSAM2's estimate";
        return;
      }
      poses[f] = it->second;
    }
    chi2 = graph::chi2(net, poses);
  };
  chi2_of(written, out.chi2);
  chi2_of(written + ".settled", out.chi2_settled);
  return out;
}

// The network with its ATs where their later frames come (stable: ties keep the file's order).
template <class Pose>
graph::Network<Pose> in_frame_order(const graph::Network<Pose>& net) {
  graph::Network<Pose> out;
  for (const auto& f : net.frames()) {
    out.add_frame(f.name, f.initial).value();
    out.frames().back().fixed = f.fixed;
  }
  std::vector<graph::AtId> order(net.at_count());
  for (graph::AtId k = 0; k < net.at_count(); ++k) order[k] = k;
  std::stable_sort(order.begin(), order.end(), [&](graph::AtId a, graph::AtId b) {
    return std::max(net.at(a).from, net.at(a).to) < std::max(net.at(b).from, net.at(b).to);
  });
  for (graph::AtId k : order) {
    const auto& e = net.at(k);
    out.add_at(e.name, e.from, e.to, e.at, e.file_noise, e.line).value();
    out.ats().back().kind = e.kind;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  bench::start_spawner();  // (first: a child's peak memory counts its parent's at the fork)
  std::string dir = ATNET_SHARED_DATA_DIR;
  std::vector<std::string> logs = {"2d/intel.g2o", "2d/M3500.g2o", "2d/city10000.g2o"};
  graph::RecursiveOptions o;
  bool json = false;
  std::string isam2 = std::getenv("ATNET_ISAM2") ? std::getenv("ATNET_ISAM2") : "";
  double isam2_threshold = 0.1;
  bool frame_order = false;
  std::string memory_of;  // (the child that measures the replay's peak memory)
  for (int k = 1; k < argc; ++k) {
    if (!std::strcmp(argv[k], "--isam2") && k + 1 < argc) {
      isam2 = argv[++k];
      continue;
    }
    if (!std::strcmp(argv[k], "--order") && k + 1 < argc) {
      const std::string order = argv[++k];
      if (order != "file" && order != "frame") {
        std::fprintf(stderr, "recursive_bench: --order must be file or frame, not '%s'\n",
                     order.c_str());
        return 2;
      }
      frame_order = order == "frame";
      continue;
    }
    if (!std::strcmp(argv[k], "--logs") && k + 1 < argc) {
      logs.clear();
      std::stringstream ss(argv[++k]);
      for (std::string s; std::getline(ss, s, ',');) logs.push_back(s);
    } else if (!std::strcmp(argv[k], "--threshold") && k + 1 < argc) {
      o.relinearise_threshold = std::atof(argv[++k]);
    } else if (!std::strcmp(argv[k], "--isam2-threshold") && k + 1 < argc) {
      isam2_threshold = std::atof(argv[++k]);
    } else if (!std::strcmp(argv[k], "--max-relinearisations") && k + 1 < argc) {
      o.max_relinearisations = std::atoi(argv[++k]);
    } else if (!std::strcmp(argv[k], "--interval") && k + 1 < argc) {
      o.relinearise_interval = std::atoi(argv[++k]);
    } else if (!std::strcmp(argv[k], "--aside-nonzeros") && k + 1 < argc) {
      o.refactor_aside_nonzeros = std::atof(argv[++k]);
    } else if (!std::strcmp(argv[k], "--aside-wait") && k + 1 < argc) {
      o.refactor_aside_wait_ms = std::atof(argv[++k]);
    } else if (!std::strcmp(argv[k], "--reorder-fill-ratio") && k + 1 < argc) {
      o.reorder_fill_ratio = std::atof(argv[++k]);
    } else if (!std::strcmp(argv[k], "--json")) {
      json = true;
    } else if (!std::strcmp(argv[k], "--slowest") && k + 1 < argc) {
      slowest_wanted = std::atoi(argv[++k]);
    } else if (!std::strcmp(argv[k], "--memory-of") && k + 1 < argc) {
      memory_of = argv[++k];
    } else {
      dir = argv[k];
    }
  }
  if (!memory_of.empty()) {  // the replay alone, with the query after every step
    auto any = io::read_network(memory_of);
    if (!any) return 1;
    int status = 0;
    std::visit(
        [&](const auto& l) {
          const auto net = frame_order ? in_frame_order(l.network) : l.network;
          if (!run(memory_of, net, o, /*batch=*/false).error.empty()) status = 1;
        },
        any.value());
    return status;
  }
  // The replay's peak memory, in a child process as iSAM2's is measured.
  auto peak_of = [&](const std::string& path) -> long {
    char t[64], iv[32], a[64], m[32], f[64], w[64];
    std::snprintf(w, sizeof w, "%.17g", o.refactor_aside_wait_ms);
    std::snprintf(t, sizeof t, "%.17g", o.relinearise_threshold);
    std::snprintf(iv, sizeof iv, "%d", o.relinearise_interval);
    std::snprintf(a, sizeof a, "%.17g", o.refactor_aside_nonzeros);
    std::snprintf(m, sizeof m, "%d", o.max_relinearisations);
    std::snprintf(f, sizeof f, "%.17g", o.reorder_fill_ratio);
    const bench::Run r = bench::run({"/proc/self/exe", "--memory-of", path, "--order",
                                     frame_order ? "frame" : "file", "--threshold", t,
                                     "--interval", iv, "--aside-nonzeros", a, "--aside-wait", w,
                                     "--max-relinearisations", m, "--reorder-fill-ratio", f});
    return r.status == 0 ? r.peak_kb : 0;
  };
  if (!std::filesystem::exists(dir)) {
    if (json) {
      std::printf("[]\n");
    } else {
      std::printf("recursive_bench: no data folder %s (shared data absent); nothing to measure\n",
                  dir.c_str());
    }
    return 0;
  }
  if (!json) {
    std::printf("re-linearisation threshold %g, at most every %d ATs, at most %d in a row; ATs in "
                "%s order\n\n",
                o.relinearise_threshold, o.relinearise_interval, o.max_relinearisations,
                frame_order ? "frame" : "file");
    std::printf(
        "| log | frames | ATs | online s | step median ms | step p99 ms | step max ms | "
        "relins | reorders | χ² online | final relin s (its) | χ² final | χ² batch | rel. gap | "
        "batch s | online/batch |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        "\n");
  }
  std::vector<std::string> objects;
  std::vector<std::pair<Result, Isam2>> side_by_side;
  for (const auto& log : logs) {
    const auto path = std::filesystem::path(dir) / log;
    Result r;
    r.log = std::filesystem::path(log).stem().string();
    if (!std::filesystem::exists(path)) {
      r.error = "missing";
    } else if (auto any = io::read_network(path.string()); !any) {
      r.error = any.error().message;
    } else {
      std::visit(
          [&](const auto& l) {
            const auto net = frame_order ? in_frame_order(l.network) : l.network;
            r = run(r.log, net, o);
            r.peak_kb = peak_of(path.string());
            if (!isam2.empty())
              side_by_side.push_back(
                  {r, run_isam2(isam2, path.string(), net, isam2_threshold, frame_order)});
          },
          any.value());
    }
    if (json) {
      std::string o = json_of(r);
      if (!isam2.empty() && !side_by_side.empty() && side_by_side.back().first.log == r.log &&
          side_by_side.back().second.error.empty() && r.error.empty()) {
        const Isam2& i = side_by_side.back().second;
        char buf[512];
        std::snprintf(buf, sizeof buf,
                      ", \"isam2\": {\"seconds\": %.6f, \"chi2_last_step\": %.12g, "
                      "\"chi2_settled\": %.12g, \"step_median_ms\": %.6f, \"step_p99_ms\": %.6f, "
                      "\"step_max_ms\": %.6f, \"peak_mb\": %.1f}}",
                      i.seconds, i.chi2, i.chi2_settled, i.step_median_ms, i.step_p99_ms,
                      i.step_max_ms, i.peak_kb / 1024.0);
        o = o.substr(0, o.size() - 1) + buf;  // (into the log's object)
      }
      objects.push_back(o);
    } else {
      print_row(r);
      std::fflush(stdout);
    }
  }
  if (!json && isam2.empty()) {
    std::printf("\nrecursive_bench: GTSAM's iSAM2 not measured (set ATNET_ISAM2 or --isam2: "
                "bench/peers/README.md)\n");
  } else if (!json) {
    std::printf(
        "\niSAM2 (threshold %g, re-linearisation every 10 updates; an update per AT and a "
        "marginal query of the newest pose after each) in the same run:\n\n"
        "| log | iSAM2 s | atnet s | iSAM2 / atnet | χ² last step iSAM2 | χ² iSAM2 settled | χ² "
        "online atnet | step median ms iSAM2 / atnet | p99 ms iSAM2 / atnet | worst ms iSAM2 / "
        "atnet | peak MB iSAM2 / atnet |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        o.relinearise_threshold);
    for (const auto& [r, i] : side_by_side) {
      if (!i.error.empty() || !r.error.empty()) {
        std::printf("| %s | failed: %s |\n", r.log.c_str(), (i.error + r.error).c_str());
        continue;
      }
      std::printf("| %s | %.3f | %.3f | %.2f | %.6g | %.6g | %.6g | %.3f / %.3f | %.3f / %.3f | %.2f / %.2f | %.1f / %.1f |\n",
                  r.log.c_str(), i.seconds, r.online_s, i.seconds / r.online_s, i.chi2,
                  i.chi2_settled, r.chi2_online, i.step_median_ms, r.step_median_ms, i.step_p99_ms,
                  r.step_p99_ms, i.step_max_ms, r.step_max_ms, i.peak_kb / 1024.0,
                  r.peak_kb / 1024.0);
    }
  }
  if (json) {
    std::printf("[\n");
    for (std::size_t k = 0; k < objects.size(); ++k)
      std::printf("  %s%s\n", objects[k].c_str(), k + 1 < objects.size() ? "," : "");
    std::printf("]\n");
  }
}
