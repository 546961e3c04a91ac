// One logged network solved as `atnet solve` solves it: read, solve, optionally write the
// optimised network and its JSON report into a folder. Shared by `atnet solve` and the Python
// package's batch solving (python/), so both give the same keys and write the same files.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "common.hpp"

namespace atnet::cli {

struct SolveFileOptions {
  SolveOptions solve;
  bool skip_bad = false;
  std::optional<std::string> out_dir;  ///< write FILE's optimised network and FILE.json here
  bool force = false;                  ///< replace existing output files
  bool covariances = false;            ///< every frame's marginal in the report (key marginals)
};

/// What became of one file.
struct Outcome {
  std::string file;
  bool ok = false;
  bool input_error = false;  ///< bad input or usage (exit 2), not a failed computation (exit 1)
  std::string error;
  int frames = 0, ats = 0, iterations = 0;
  double chi2_initial = 0, chi2_final = 0, seconds = 0;
  bool converged = false;
  std::string reason;
  std::vector<std::string> warnings;  ///< solution_warnings
  std::string frames_json;            ///< with covariances: every frame's pose and covariance
  std::optional<OutlierReport> outliers;  ///< with --outliers: the ATs left out
};

/// Solves one file; never throws, never prints except the reader's warnings (report_read).
Outcome solve_file(const std::string& file, const SolveFileOptions& options);

/// `atnet solve --json`'s object for the outcome: file frames ats iterations chi2_initial
/// chi2_final converged stop_reason warnings seconds (outliers) (marginals), or file error.
std::string json_of(const Outcome& o);

/// Creates the output folder if missing; an Error if it exists and is not a folder.
Status prepare_out_dir(const std::string& dir);

}  // namespace atnet::cli
