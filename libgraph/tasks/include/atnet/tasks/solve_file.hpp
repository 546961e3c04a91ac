/// @file
/// @brief One logged network solved as `atnet solve` solves it: read, calibrated and cleared of
/// false ATs when asked, solved, and optionally written with its JSON report into a folder. The
/// command line's solve and Python's batch solving (atnet.batch) both run this, so both give the
/// same keys and write the same files.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/batch/certify.hpp"
#include "atnet/io/json.hpp"
#include "atnet/tasks/solve_request.hpp"

namespace atnet::tasks {

struct SolveFileOptions {
  SolveRequest solve;
  bool skip_bad = false;               ///< skip bad ATs (the reader's skip_bad_ats)
  std::optional<std::string> out_dir;  ///< write FILE's optimised network and FILE.json here
  bool force = false;                  ///< replace existing output files
  bool covariances = false;            ///< every frame's marginal in the report (key marginals)
  /// The certificate of global optimality of the answer (graph/batch/certify.hpp; key
  /// certificate); one that fails adds the warning "not certified: ...".
  bool certify = false;
  graph::CertifyOptions certificate;
  /// Solve through the isotropic problem: each AT's information read as its isotropic
  /// reduction (io::ReadOptions::isotropic), and the answer the certified optimum of that
  /// problem (graph::certified_optimum from the solve's answer), its certificate reported.
  bool isotropic = false;
};

/// A certificate's figures for the reports (graph::Certificate without the poses).
struct CertificateReport {
  bool certified = false;
  double lambda_min = 0, tolerance = 0, suboptimality_bound = 0, seconds = 0;
  double isotropic_cost = 0, estimate_isotropic_cost = 0, rotation_change = 0;
  int refine_iterations = 0;
  bool refine_converged = false;
};

template <class Pose>
CertificateReport certificate_report(const graph::Certificate<Pose>& c);

/// "certified global optimum of the isotropic problem (λ_min(S) -6.7e-16 ≥ -5e-07, suboptimality
/// ≤ 0.0017; rotations within 0.016 rad of the answer's)" or "not certified: the answer may be a
/// local minimum (λ_min(S) -3.2 < -5e-07; the bound: 123 above the optimum, isotropic
/// problem)": what a person reads of it.
std::string certificate_line(const CertificateReport& c);

/// What became of one file.
struct Outcome {
  std::string file;
  bool ok = false;
  bool input_error = false;  ///< bad input or usage (exit 2), not a failed computation (exit 1)
  std::string error;
  /// Lines for a person, in the order they arose: the reader's (io::read_notes) and the
  /// calibration's summary ("FILE: calibrated: ...").
  std::vector<std::string> notes;
  int frames = 0, ats = 0, iterations = 0;
  double chi2_initial = 0, chi2_final = 0, seconds = 0;
  bool converged = false;
  std::string reason;
  std::vector<std::string> warnings;      ///< graph::solution_warnings
  std::string frames_json;                ///< with covariances: every frame's pose and covariance
  std::optional<OutlierReport> outliers;  ///< with the outliers option: the ATs left out
  std::optional<CertificateReport> certificate;  ///< with the certify option
  std::string certificate_error;  ///< with the certify option: why there is no certificate
};

/// Solves one file. Never throws, prints nothing.
Outcome solve_file(const std::string& file, const SolveFileOptions& options);

/// `atnet solve --json`'s object for the outcome: file frames ats iterations chi2_initial
/// chi2_final converged stop_reason warnings seconds (outliers) (certificate) (marginals), or
/// file error.
std::string json_of(const Outcome& o);

/// A certificate's keys, written into an open object: certified lambda_min tolerance
/// suboptimality_bound seconds isotropic_cost estimate_isotropic_cost rotation_change
/// refine_iterations refine_converged problem ("isotropic").
void json_certificate_keys(io::Json& j, const CertificateReport& c);

/// An "outliers" key in an open object: [{name line from to chi2 threshold}, ...].
void json_outliers(io::Json& j, const OutlierReport& report);

/// Creates the output folder if missing; an Error if it exists and is not a folder.
Status prepare_out_dir(const std::string& dir);

}  // namespace atnet::tasks
