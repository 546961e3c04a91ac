// atnet: the command line. Results on stdout, messages on stderr; exit 0 on success, 1 on a failed
// computation, 2 on bad usage or bad input.
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "commands.hpp"

namespace {

struct Command {
  const char* name;
  const char* summary;
  int (*run)(const std::vector<std::string>& args);
};

const Command kCommands[] = {
    {"solve", "batch-solve logged networks with the global-frame estimator", atnet::cli::run_solve},
    {"query", "the AT between any two frames, with covariance and confidence ellipse",
     atnet::cli::run_query},
    {"chain", "compound the ATs along a path of frames, optionally merging with sensed ATs",
     atnet::cli::run_chain},
    {"compare", "reducer vs global vs recursive estimator vs Monte Carlo for one pair of frames",
     atnet::cli::run_compare},
    {"plan", "how much would a proposed sensing help? covariance and region probability after it",
     atnet::cli::run_plan},
    {"mc", "Monte Carlo check of a query (Section 6.3), with an SVG like Fig. 5",
     atnet::cli::run_mc},
    {"reduce", "the series-parallel reducer's AT between two frames, with its expression",
     atnet::cli::run_reduce},
    {"plot", "the network drawn to scale with each frame's ellipse (SVG)", atnet::cli::run_plot},
    {"simulate", "a synthetic Manhattan-world log with its ground truth", atnet::cli::run_simulate},
    {"info", "what a network file holds: counts, dimension, components, skipped records",
     atnet::cli::run_info},
};

void usage(std::FILE* out) {
  std::fprintf(out,
               "usage: atnet COMMAND [ARGS...]\n\n"
               "Reasoning about uncertain spatial relationships (Smith & Cheeseman, 1986).\n\n"
               "commands:\n");
  for (const auto& c : kCommands) std::fprintf(out, "  %-8s %s\n", c.name, c.summary);
  std::fprintf(out, "\n'atnet COMMAND --help' describes each command.\n");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    usage(stderr);
    return 2;
  }
  const std::string cmd = argv[1];
  if (cmd == "--help" || cmd == "-h" || cmd == "help") {
    usage(stdout);
    return 0;
  }
  if (cmd == "--version") {
    std::printf("atnet 0.1.0\n");
    return 0;
  }
  for (const auto& c : kCommands) {
    if (cmd == c.name) return c.run(std::vector<std::string>(argv + 2, argv + argc));
  }
  std::fprintf(stderr, "atnet: unknown command '%s'\n\n", cmd.c_str());
  usage(stderr);
  return 2;
}
