// The command dispatcher: `atnet COMMAND ARGS...` without the process (main.cpp is only argv).
#include "cli.hpp"

#include <cstdio>
#include <string>
#include <vector>

#include "atnet/version.hpp"
#include "commands.hpp"

namespace atnet::cli {

namespace {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(const std::vector<std::string>& args);
};

const Command kCommands[] = {
    {"solve", "batch-solve logged networks with the global-frame estimator", run_solve},
    {"certify", "is the answer the global optimum? SE-Sync's certificate (isotropic problem)",
     run_certify},
    {"query", "the AT between any two frames, with covariance and confidence ellipse",
     run_query},
    {"chain", "compound the ATs along a path of frames, optionally merging with sensed ATs",
     run_chain},
    {"compare", "reducer vs global vs recursive estimator vs Monte Carlo for one pair of frames",
     run_compare},
    {"plan", "how much would a proposed sensing help? covariance and region probability after it",
     run_plan},
    {"replay", "a log through the recursive estimator step by step, gating its sensings",
     run_replay},
    {"calibrate", "estimate the log's noise scales per group of ATs (variance components)",
     run_calibrate},
    {"mc", "Monte Carlo check of a query (Section 6.3), with an SVG like Fig. 5",
     run_mc},
    {"reduce", "the series-parallel reducer's AT between two frames, with its expression",
     run_reduce},
    {"serve", "keep maps solved and answer HTTP (queries, additions, the viewer)", run_serve},
    {"plot", "the network drawn to scale with each frame's ellipse (SVG)", run_plot},
    {"simulate", "a synthetic Manhattan-world log with its ground truth", run_simulate},
    {"info", "what a network file holds: counts, dimension, components, skipped records",
     run_info},
};

void usage(std::FILE* out) {
  std::fprintf(out,
               "usage: atnet COMMAND [ARGS...]\n\n"
               "Reasoning about uncertain spatial relationships (Smith & Cheeseman, 1986).\n\n"
               "commands:\n");
  for (const auto& c : kCommands) std::fprintf(out, "  %-9s %s\n", c.name, c.summary);
  std::fprintf(out, "\n'atnet COMMAND --help' describes each command.\n");
}

}  // namespace

int run(const std::vector<std::string>& argv) {
  if (argv.empty()) {
    usage(stderr);
    return 2;
  }
  const std::string& cmd = argv[0];
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    usage(stdout);
    return 0;
  }
  if (cmd == "--version") {
    std::printf("atnet %s\n", atnet::version());
    return 0;
  }
  for (const auto& c : kCommands) {
    if (cmd == c.name) return c.run(std::vector<std::string>(argv.begin() + 1, argv.end()));
  }
  std::fprintf(stderr, "atnet: unknown command '%s'\n\n", cmd.c_str());
  usage(stderr);
  return 2;
}

}  // namespace atnet::cli
