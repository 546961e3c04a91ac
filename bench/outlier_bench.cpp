// False loop closures on the real logs in ../shared/data: each log corrupted with random, local
// and grouped false closures (graph/network/simulate.hpp's add_false_closures, fractions of its real loop
// closures), then solved by atnet's robust solve (graph/batch/outliers.hpp) and, when a GTSAM build is
// given, by GTSAM's graduated non-convexity (GNC with TLS, odometry as known inliers, from the
// odometry start) in the same run. Per case: how many false closures were named, how many real
// ones were rejected, the ATE (rms and worst position error, frame 0 aligned) against the clean
// log's optimum, and the time next to the clean solve's; the recursive form's online decisions
// (replay with the χ² gate on every loop closure) beside the batch ones.
//
// usage: outlier_bench [DATA_DIR] [--logs a.g2o,b.g2o] [--kinds random,local,grouped]
//                      [--fractions 0.1,0.3,0.5] [--seeds 1,2] [--gtsam PATH] [--gtsam-limit S]
//                      [--no-online] [--noise file|data] [--json]
// --seeds: the draws of false closures for each case (one row each; --seed N is --seeds N). One
// draw hides failures (session 17: FR079 with 10% random false closures failed on the second
// draw only), so a table for a closing note takes two or more.
// --noise data: atnet's threshold scaled by the noise the loop closures show
// (OutlierOptions::scale_from_data, the command line's --outlier-noise data).
// PATH (or the environment variable ATNET_GTSAM_GNC) is a program built on GTSAM outside the
// project (bench/peers/README.md): `PATH IN.g2o OUT.g2o` solves IN with GNC and writes OUT.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "atnet/gaussian.hpp"
#include "atnet/graph/network/residual.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/batch/outliers.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/network/simulate.hpp"
#include "atnet/io/network_io.hpp"
#include "child_process.hpp"

namespace {

using namespace atnet;
using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

struct Ate {
  double rms = NAN, max = NAN;
};

// Position error of `poses` against `ref`, both expressed relative to frame 0.
template <class Pose>
Ate ate(const std::vector<Pose>& poses, const std::vector<Pose>& ref) {
  Ate a;
  if (poses.size() != ref.size() || poses.empty()) return a;
  double s = 0, m = 0;
  for (std::size_t f = 0; f < poses.size(); ++f) {
    const auto p = atnet::between(poses[0], poses[f]).translation();
    const auto q = atnet::between(ref[0], ref[f]).translation();
    const double d = (p - q).norm();
    s += d * d;
    m = std::max(m, d);
  }
  a.rms = std::sqrt(s / poses.size());
  a.max = m;
  return a;
}

struct Decisions {
  int false_named = 0, real_rejected = 0;
  double seconds = 0;
  Ate ate;
  std::string error;
};

// How a set of rejected ATs compares with the truth of the case.
Decisions judge(const std::vector<graph::AtId>& rejected, const std::set<graph::AtId>& planted) {
  Decisions d;
  for (graph::AtId k : rejected) (planted.count(k) ? d.false_named : d.real_rejected)++;
  return d;
}

struct Row {
  std::string log, kind;
  double fraction = 0;
  std::uint64_t seed = 0;  // the draw (0 for the clean log)
  int real_closures = 0, false_closures = 0;
  double clean_s = 0;
  Decisions atnet, online, gtsam;
  double tls_ratio = NAN;  // the answer's truncated cost over the clean optimum's
  bool have_online = false, have_gtsam = false;
};

std::string fmt(double v, int prec = 3) {
  if (!std::isfinite(v)) return "-";
  char b[64];
  std::snprintf(b, sizeof b, "%.*g", prec, v);
  return b;
}

template <class Pose>
void run_log(const std::string& path, const graph::Network<Pose>& clean,
             const std::vector<std::string>& kinds, const std::vector<double>& fractions,
             const std::vector<std::uint64_t>& seeds, const std::string& gtsam, double gtsam_limit, bool online,
             bool noise_from_data, std::vector<Row>& rows) {
  graph::OutlierOptions oo;
  oo.scale_from_data = noise_from_data;
  const std::string name = std::filesystem::path(path).stem().string();
  graph::EstimateOptions eo;
  // The clean optimum and its time (best of three).
  double clean_s = 1e300;
  graph::Estimate<Pose> opt;
  for (int r = 0; r < 3; ++r) {
    const auto t0 = Clock::now();
    auto e = graph::estimate(clean, eo);
    const double s = since(t0);
    if (!e) {
      std::fprintf(stderr, "%s: clean solve failed: %s\n", name.c_str(), e.error().message.c_str());
      return;
    }
    clean_s = std::min(clean_s, s);
    opt = std::move(e).value();
  }
  int real_closures = 0;
  for (graph::AtId k = 0; k < clean.at_count(); ++k) real_closures += !graph::is_odometry(clean, k);
  // The clean log itself: nothing should be rejected.
  {
    Row row{name, "clean", 0.0, 0, real_closures, 0, clean_s};
    const auto t0 = Clock::now();
    auto r = graph::estimate_without_outliers(clean, eo, oo);
    row.atnet.seconds = since(t0);
    if (!r) {
      row.atnet.error = r.error().message;
    } else {
      std::vector<graph::AtId> rej;
      for (const auto& o : r->outliers) rej.push_back(o.at);
      row.atnet = judge(rej, {});
      row.atnet.seconds = since(t0);
      row.atnet.ate = ate(r->estimate.poses, opt.poses);
      std::fprintf(stderr, "%s clean: chi2 %.9g (plain %.9g), %zu rejected\n", name.c_str(),
                   r->estimate.chi2_final, opt.chi2_final, r->outliers.size());
    }
    rows.push_back(row);
  }
  graph::Network<Pose> at_optimum = clean;
  for (graph::FrameId f = 0; f < clean.frame_count(); ++f) at_optimum.frames()[f].initial = opt.poses[f];
  for (const auto& kind_name : kinds) {
    graph::FalseClosureOptions fo;
    fo.kind = graph::parse_option<graph::FalseClosureKind>("kind", kind_name).value();
    for (double fraction : fractions) for (std::uint64_t seed : seeds) {
      fo.fraction = fraction;
      fo.seed = seed;
      // Local false closures are off by metres from the clean optimum's relations.
      auto c = graph::add_false_closures(at_optimum, fo);
      if (c)
        for (graph::FrameId f = 0; f < clean.frame_count(); ++f)
          c->network.frames()[f].initial = clean.frame(f).initial;
      Row row{name, kind_name, fraction, seed, real_closures, 0, clean_s};
      if (!c) {
        row.atnet.error = c.error().message;
        rows.push_back(row);
        continue;
      }
      const std::set<graph::AtId> planted(c->false_ats.begin(), c->false_ats.end());
      row.false_closures = static_cast<int>(planted.size());
      const auto t0 = Clock::now();
      auto r = graph::estimate_without_outliers(c->network, eo, oo);
      const double s = since(t0);
      if (!r) {
        row.atnet.error = r.error().message;
      } else {
        std::vector<graph::AtId> rej;
        for (const auto& o : r->outliers) rej.push_back(o.at);
        row.atnet = judge(rej, planted);
        row.atnet.ate = ate(r->estimate.poses, opt.poses);
        // The truncated cost of the answer against the clean optimum's (each false AT at c²):
        // below 1, the noise model itself prefers the answer (false ATs it cannot tell apart).
        auto tls = [&](const std::vector<Pose>& p) {
          double t = 0;
          for (graph::AtId k = 0; k < c->network.at_count(); ++k) {
            const auto& e = c->network.at(k);
            const auto err = graph::measurement_error(e.at.mean, p[e.from], p[e.to]);
            const double x = err.dot(e.file_noise->information * err);
            t += graph::is_odometry(c->network, k) ? x : std::min(x, r->threshold);
          }
          return t;
        };
        row.tls_ratio = tls(r->estimate.poses) / tls(opt.poses);
      }
      row.atnet.seconds = s;
      if (online) {
        graph::RecursiveOptions ro;
        ro.gate_loop_closures = true;
        graph::ReplayReport rep;
        const auto t1 = Clock::now();
        auto m = graph::replay(c->network, ro, {}, &rep);
        if (m) (void)m->relinearise();
        row.online.seconds = since(t1);
        row.have_online = true;
        if (!m) {
          row.online.error = m.error().message;
        } else {
          std::vector<graph::AtId> rej;
          for (const auto& o : rep.sensings)
            if (!o.applied && o.at >= 0) rej.push_back(o.at);
          row.online = judge(rej, planted);
          row.online.seconds = since(t1);
          // The map's frames are in the order the replay met them: by name.
          std::vector<Pose> mp(clean.frame_count());
          for (graph::FrameId f = 0; f < clean.frame_count(); ++f) {
            auto id = m->network().find_frame(clean.frame(f).name);
            if (id) mp[f] = m->pose(*id);
          }
          row.online.ate = ate(mp, opt.poses);
        }
      }
      if (!gtsam.empty()) {
        row.have_gtsam = true;
        const std::string in = std::filesystem::temp_directory_path() /
                               ("atnet_outliers_" + std::to_string(getpid()) + ".g2o");
        const std::string out = in + ".out.g2o";
        auto text = io::write_network(c->network, io::Format::kG2o);
        if (!text || !io::write_file_atomic(in, text.value(), true)) {
          row.gtsam.error = "cannot write the case";
        } else {
          std::filesystem::remove(out);
          const auto run = bench::run({gtsam, in, out});
          row.gtsam.seconds = bench::last_number_after(run.output, "gnc_seconds");
          if (run.status != 0) {
            row.gtsam.error = run.status == 128 + 9 ? "over " + fmt(gtsam_limit) + " s"
                                                    : "exit " + std::to_string(run.status);
          } else {
            // The peer prints "rejected K" lines (K: the AT's index among the file's edges).
            std::vector<graph::AtId> rej;
            std::istringstream lines(run.output);
            for (std::string line; std::getline(lines, line);)
              if (line.rfind("rejected ", 0) == 0) rej.push_back(std::stoi(line.substr(9)));
            row.gtsam = judge(rej, planted);
            row.gtsam.seconds = bench::last_number_after(run.output, "gnc_seconds");
            auto solved = io::read_network<Pose>(out);
            if (solved) {
              std::vector<Pose> sp(clean.frame_count());
              for (graph::FrameId f = 0; f < clean.frame_count(); ++f) {
                auto id = solved->network.find_frame(clean.frame(f).name);
                if (id && solved->network.frame(*id).initial)
                  sp[f] = *solved->network.frame(*id).initial;
              }
              row.gtsam.ate = ate(sp, opt.poses);
            } else {
              row.gtsam.error = "no output: " + solved.error().message;
            }
          }
        }
        std::filesystem::remove(in);
        std::filesystem::remove(out);
      }
      rows.push_back(row);
      std::fprintf(stderr, "%s %s %.2f seed %llu: %d/%d named, %d real rejected, ATE %s m, %.3f s\n",
                   name.c_str(), kind_name.c_str(), fraction,
                   static_cast<unsigned long long>(seed), row.atnet.false_named,
                   row.false_closures, row.atnet.real_rejected, fmt(row.atnet.ate.rms).c_str(),
                   row.atnet.seconds);
    }
  }
}

// A number for the JSON output (null when not finite).
std::string jnum(double v) { return std::isfinite(v) ? fmt(v, 9) : "null"; }

std::string cell(const Decisions& d, int planted, bool show) {
  if (!show) return "| | | | ";
  if (!d.error.empty()) return "| " + d.error + " | | | ";
  return "| " + std::to_string(d.false_named) + "/" + std::to_string(planted) + " | " +
         std::to_string(d.real_rejected) + " | " + fmt(d.ate.rms, 2) + " (" + fmt(d.ate.max, 2) +
         ") | " + fmt(d.seconds, 3) + " ";
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = ATNET_SHARED_DATA_DIR;
  std::vector<std::string> logs = {"2d/intel.g2o", "2d/M3500.g2o", "2d/FR079.g2o",
                                   "2d/city10000.g2o", "3d/sphere2500.g2o",
                                   "3d/parking-garage.g2o"};
  std::vector<std::string> kinds = {"random", "local", "grouped"};
  std::vector<double> fractions = {0.1, 0.3, 0.5};
  std::vector<std::uint64_t> seeds = {1};
  std::string gtsam = std::getenv("ATNET_GTSAM_GNC") ? std::getenv("ATNET_GTSAM_GNC") : "";
  double gtsam_limit = 300;
  bool json = false, online = true, noise_from_data = false;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    auto next = [&]() -> std::string { return k + 1 < argc ? argv[++k] : ""; };
    if (a == "--logs") logs = bench::split_list(next());
    else if (a == "--kinds") kinds = bench::split_list(next());
    else if (a == "--fractions") {
      fractions.clear();
      for (const auto& f : bench::split_list(next())) fractions.push_back(std::stod(f));
    } else if (a == "--seed" || a == "--seeds") {
      seeds.clear();
      for (const auto& v : bench::split_list(next())) seeds.push_back(std::stoull(v));
    }
    else if (a == "--gtsam") gtsam = next();
    else if (a == "--gtsam-limit") gtsam_limit = std::stod(next());
    else if (a == "--no-online") online = false;
    else if (a == "--noise") noise_from_data = next() == "data";
    else if (a == "--json") json = true;
    else if (a.rfind("--", 0) == 0) {
      std::fprintf(stderr, "outlier_bench: unknown option %s\n", a.c_str());
      return 2;
    } else dir = a;
  }
  bench::start_spawner(gtsam_limit);
  if (!std::filesystem::is_directory(dir)) {
    std::printf("outlier_bench: skipped: no data folder %s (../shared/data)\n", dir.c_str());
    return 0;
  }
  if (gtsam.empty())
    std::fprintf(stderr, "outlier_bench: GTSAM's GNC not measured (set ATNET_GTSAM_GNC or --gtsam)\n");
  std::vector<Row> rows;
  for (const auto& log : logs) {
    const std::string path = dir + "/" + log;
    auto r = io::read_network(path);
    if (!r) {
      std::fprintf(stderr, "outlier_bench: %s: skipped: %s\n", log.c_str(), r.error().message.c_str());
      continue;
    }
    std::visit([&](const auto& l) {
      run_log(path, l.network, kinds, fractions, seeds, gtsam, gtsam_limit, online, noise_from_data,
              rows);
    }, r.value());
  }
  if (json) {
    std::printf("[");
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      auto obj = [](const Decisions& d) {
        return "{\"false_named\": " + std::to_string(d.false_named) + ", \"real_rejected\": " +
               std::to_string(d.real_rejected) + ", \"ate_rms\": " + jnum(d.ate.rms) +
               ", \"ate_max\": " + jnum(d.ate.max) + ", \"seconds\": " + jnum(d.seconds) +
               ", \"error\": \"" + d.error + "\"}";
      };
      std::printf("%s{\"log\": \"%s\", \"kind\": \"%s\", \"fraction\": %g, \"seed\": %llu, "
                  "\"real_closures\": %d, \"false_closures\": %d, \"clean_s\": %g, "
                  "\"tls_ratio\": %s, \"atnet\": %s, \"online\": %s, \"gtsam\": %s}",
                  k ? ",\n " : "", r.log.c_str(), r.kind.c_str(), r.fraction,
                  static_cast<unsigned long long>(r.seed), r.real_closures,
                  r.false_closures, r.clean_s, jnum(r.tls_ratio).c_str(), obj(r.atnet).c_str(),
                  r.have_online ? obj(r.online).c_str() : "null",
                  r.have_gtsam ? obj(r.gtsam).c_str() : "null");
    }
    std::printf("]\n");
    return 0;
  }
  std::printf("| log | case | closures real / false | clean solve s | atnet named | real rejected | "
              "ATE rms (max) m | s | × clean | TLS cost / clean's | online named | real rejected | ATE rms (max) | s "
              "| GTSAM GNC named | real rejected | ATE rms (max) | s | GTSAM / atnet |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    std::string kase = r.kind == "clean" ? "clean" : r.kind + " " + fmt(100 * r.fraction) + "%";
    if (seeds.size() > 1 && r.kind != "clean") kase += " (seed " + std::to_string(r.seed) + ")";
    std::printf("| %s | %s | %d / %d | %s %s| %s | %s %s%s| %s |\n", r.log.c_str(), kase.c_str(),
                r.real_closures, r.false_closures, fmt(r.clean_s, 3).c_str(),
                cell(r.atnet, r.false_closures, true).c_str(), fmt(r.atnet.seconds / r.clean_s, 3).c_str(),
                fmt(r.tls_ratio, 4).c_str(),
                cell(r.online, r.false_closures, r.have_online).c_str(),
                cell(r.gtsam, r.false_closures, r.have_gtsam).c_str(),
                r.have_gtsam && r.gtsam.error.empty() ? fmt(r.gtsam.seconds / r.atnet.seconds, 3).c_str()
                                                      : "");
  }
  return 0;
}
