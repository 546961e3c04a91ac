// The benchmarks' whole-process measurements: a child program's wall time, peak resident
// memory (wait4's ru_maxrss) and output, and the helpers to read numbers from that output.
//
// Children are started by a small process forked when the benchmark starts (start_spawner(),
// first thing in main): a child's peak resident memory counts the memory of the process it was
// forked from, so children of the benchmark itself, after it has read a large log, would all
// show at least its size.
#pragma once

#include <string>
#include <vector>

namespace atnet::bench {

struct Run {
  double seconds = 0;
  long peak_kb = 0;
  int status = -1;     // the exit status, 128 + the signal if killed by one
  std::string output;  // stdout and stderr
};

/// The command line of the whole-process benchmarks:
///   [DATA_DIR] [--atnet PATH] [--g2o PATH] [--logs a.g2o,b.g2o] [--repeats N] [--json]
/// over `defaults`; the g2o binary defaults to the environment variable ATNET_G2O.
struct Options {
  std::string dir, atnet, g2o;
  std::vector<std::string> logs;
  int repeats = 1;
  bool json = false;
};
Options parse_options(int argc, char** argv, Options defaults);

/// What a benchmark needs to know of a log before running programs on it (read in-process).
struct LogFacts {
  int dim = 0, frames = 0, ats = 0;
  std::string first, last;  ///< the names of its first and last frames
  std::string error;        ///< non-empty: the log could not be read
};
LogFacts read_log_facts(const std::string& path);

/// Forks the spawner; call once, before the benchmark grows. A child still running after
/// `limit_seconds` (0: no limit) is killed; its status is then 128 + SIGKILL.
void start_spawner(double limit_seconds = 0);
/// Runs `args` (args[0] a path) through the spawner and waits for it.
Run run(const std::vector<std::string>& args);

/// g2o's command line for a batch solve of `path`: Gauss-Newton with `solver`, from the file's
/// poses or (guess) its spanning-tree start, to a gain of 1e-6 (-i -1), printing its χ² (-v).
std::vector<std::string> g2o_solve_args(const std::string& g2o, const std::string& solver,
                                        bool guess, const std::string& path);

/// g2o's final χ² in its -v output: the last "chi2=", or "Initial chi2 =" when it took no
/// iteration (NaN if neither).
double g2o_chi2(const Run& r);

/// The items of a comma-separated list (--logs a.g2o,b.g2o), empty ones dropped.
std::vector<std::string> split_list(const std::string& s);

/// The last number after `key` in the text (NaN if none).
double last_number_after(const std::string& text, const std::string& key);
double median(std::vector<double> v);

}  // namespace atnet::bench
