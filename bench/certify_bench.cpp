// The certificate of global optimality (graph/batch/certify.hpp) on the standard logs in
// ../shared/data, timed beside atnet's own batch solve of the same log in the same run (both in
// this process, after reading; the best of --repeat runs of each). Per log: the solve's time and
// χ², the certificate's time and its ratio to the solve, certified or not, λ_min(S) with the
// tolerance, the suboptimality bound, how far the isotropic optimum's rotations are from the
// solve's, and the refinement's Newton steps. SE-Sync's published times for its whole certified
// solve (Rosen et al., on a Xeon laptop) are printed beside the whole certified solve here
// (--init certified, then the certificate of its answer) where the log is one of theirs.
//
// usage: certify_bench [DATA_DIR] [--logs a.g2o,b.g2o] [--repeat N] [--threads N] [--json]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "atnet/graph/batch/certify.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/io/network_io.hpp"
#include "child_process.hpp"

namespace {

using namespace atnet;
using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

struct Row {
  std::string log;
  int frames = 0, ats = 0;
  double solve_s = NAN, chi2 = NAN, certify_s = NAN;
  bool certified = false;
  double lambda_min = NAN, tolerance = NAN, bound = NAN, rotation_change = NAN;
  int newton = 0, eigen = 0;
  double refine_s = NAN;
  // The whole certified solve: --init certified, then the certificate of its answer.
  double certified_solve_s = NAN, certified_chi2 = NAN;
  bool certified_solve_certified = false;
  std::string error;
};

// SE-Sync's whole certified solve as published (Rosen & Carlone, IROS 2017 workshop; seconds).
const std::map<std::string, double> kSeSyncPublished = {
    {"M3500.g2o", 0.080},      {"city10000.g2o", 1.576},      {"intel.g2o", 0.071},
    {"ais2klinik.g2o", 1.981}, {"sphere2500.g2o", 0.580},     {"torus3D.g2o", 0.284},
    {"parking-garage.g2o", 0.468}, {"cubicle.g2o", 0.754}};

template <class Pose>
Row run(const std::string& path, int repeat, int threads) {
  Row row;
  row.log = std::filesystem::path(path).filename().string();
  auto loaded = io::read_network<Pose>(path);
  if (!loaded) {
    row.error = loaded.error().message;
    return row;
  }
  const auto& net = loaded->network;
  row.frames = net.frame_count();
  row.ats = net.at_count();
  graph::EstimateOptions eo;
  eo.threads = threads;
  graph::CertifyOptions co;
  co.threads = threads;
  for (int r = 0; r < repeat; ++r) {
    auto t = Clock::now();
    auto e = graph::estimate(net, eo);
    const double s = since(t);
    if (!e) {
      row.error = e.error().message;
      return row;
    }
    if (!(s >= row.solve_s)) row.solve_s = s;
    row.chi2 = e->chi2_final;
    t = Clock::now();
    auto c = graph::certify(net, e->poses, e->reference.front(), co);
    const double cs = since(t);
    if (!c) {
      row.error = c.error().message;
      return row;
    }
    if (!(cs >= row.certify_s)) row.certify_s = cs;
    row.certified = c->certified;
    row.lambda_min = c->lambda_min;
    row.tolerance = c->tolerance;
    row.bound = c->suboptimality_bound;
    row.rotation_change = c->rotation_change;
    row.newton = c->refine_iterations;
    row.eigen = c->eigen_iterations;
    row.refine_s = c->refine_seconds;
    graph::EstimateOptions ec = eo;
    ec.initialisation = graph::Initialisation::kCertified;
    t = Clock::now();
    auto ce = graph::estimate(net, ec);
    if (!ce) {
      row.error = "init certified: " + ce.error().message;
      return row;
    }
    auto cc = graph::certify(net, ce->poses, ce->reference.front(), co);
    const double ws = since(t);
    if (!cc) {
      row.error = "init certified: " + cc.error().message;
      return row;
    }
    if (!(ws >= row.certified_solve_s)) row.certified_solve_s = ws;
    row.certified_chi2 = ce->chi2_final;
    row.certified_solve_certified = cc->certified;
  }
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir = ATNET_SHARED_DATA_DIR;
  std::vector<std::string> logs = {"2d/intel.g2o",      "2d/M3500.g2o",     "2d/manhattanOlson3500.g2o",
                                   "2d/city10000.g2o",  "2d/CSAIL.g2o",     "2d/ais2klinik.g2o",
                                   "2d/FR079.g2o",      "2d/MIT.g2o",       "3d/sphere2500.g2o",
                                   "3d/torus3D.g2o",    "3d/parking-garage.g2o"};
  int repeat = 3, threads = 0;
  bool json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--logs" && i + 1 < argc) {
      logs = bench::split_list(argv[++i]);
    } else if (a == "--repeat" && i + 1 < argc) {
      repeat = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else if (a == "--json") {
      json = true;
    } else if (!a.empty() && a[0] != '-') {
      dir = a;
    } else {
      std::fprintf(stderr, "usage: certify_bench [DATA_DIR] [--logs a,b] [--repeat N] [--threads N] [--json]\n");
      return 2;
    }
  }
  if (!std::filesystem::is_directory(dir)) {
    std::printf("certify_bench: skipped: the data folder %s is absent\n", dir.c_str());
    return 0;
  }
  std::vector<Row> rows;
  for (const auto& log : logs) {
    const std::string path = dir + "/" + log;
    if (!std::filesystem::exists(path)) {
      std::fprintf(stderr, "certify_bench: %s is absent\n", path.c_str());
      return 1;
    }
    std::fprintf(stderr, "certify_bench: %s ...\n", log.c_str());
    auto kind = io::read_network(path);
    const bool is3d = kind && std::holds_alternative<io::Loaded<Pose3>>(kind.value());
    rows.push_back(is3d ? run<Pose3>(path, repeat, threads) : run<Pose2>(path, repeat, threads));
  }
  if (json) {
    std::printf("[\n");
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const Row& r = rows[k];
      std::printf(
          "  {\"log\": \"%s\", \"frames\": %d, \"ats\": %d, \"solve_seconds\": %.6f, \"chi2\": %.9g, "
          "\"certify_seconds\": %.6f, \"certified\": %s, \"lambda_min\": %.6g, \"tolerance\": %.6g, "
          "\"suboptimality_bound\": %.6g, \"rotation_change\": %.6g, \"newton_steps\": %d, "
          "\"refine_seconds\": %.6f, \"eigen_iterations\": %d, \"certified_solve_seconds\": %.6f, "
          "\"certified_solve_chi2\": %.9g, \"certified_solve_certified\": %s%s%s%s}%s\n",
          r.log.c_str(), r.frames, r.ats, r.solve_s, r.chi2, r.certify_s, r.certified ? "true" : "false",
          r.lambda_min, r.tolerance, r.bound, r.rotation_change, r.newton, r.refine_s, r.eigen,
          r.certified_solve_s, r.certified_chi2, r.certified_solve_certified ? "true" : "false",
          r.error.empty() ? "" : ", \"error\": \"", r.error.c_str(), r.error.empty() ? "" : "\"",
          k + 1 < rows.size() ? "," : "");
    }
    std::printf("]\n");
    return 0;
  }
  std::printf("| log | frames | solve s | certify s | certify / solve | certified | λ_min (tolerance) | bound | rotation change rad | Newton steps (s) | eigen iterations | χ² solve | certified solve s (χ², certified) | SE-Sync published s | SE-Sync / certified solve |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows) {
    if (!r.error.empty()) {
      std::printf("| %s | %d | error: %s |\n", r.log.c_str(), r.frames, r.error.c_str());
      continue;
    }
    const auto pub = kSeSyncPublished.find(r.log);
    char published[32] = "–";
    if (pub != kSeSyncPublished.end()) std::snprintf(published, sizeof published, "%.3f", pub->second);
    char ratio[32] = "–";
    if (pub != kSeSyncPublished.end())
      std::snprintf(ratio, sizeof ratio, "%.2f", pub->second / r.certified_solve_s);
    std::printf("| %s | %d | %.3f | %.3f | %.2f | %s | %.3g (%.2g) | %.3g | %.3g | %d (%.3f) | %d | %.6g | %.3f (%.6g, %s) | %s | %s |\n",
                r.log.c_str(), r.frames, r.solve_s, r.certify_s, r.certify_s / r.solve_s,
                r.certified ? "yes" : "no", r.lambda_min, r.tolerance, r.bound, r.rotation_change,
                r.newton, r.refine_s, r.eigen, r.chi2, r.certified_solve_s, r.certified_chi2,
                r.certified_solve_certified ? "yes" : "no", published, ratio);
  }
  return 0;
}
