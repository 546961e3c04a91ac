/// @file
/// @brief The paper's Section 6.3 check of a first-order answer on a whole network: every AT is
/// redrawn from its own Gaussian (atnet/monte_carlo.hpp's AtSampler), the network is solved
/// again for each draw (the global estimator, from a warm start, or the reducer), and the AT of
/// one frame relative to another is collected. Draw k uses a generator seeded from (seed, k), so
/// the samples do not depend on the number of threads; with a time budget, how many draws are
/// made depends on the machine.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/reduce/reduce.hpp"

namespace atnet::graph {

enum class McAnswer { kGlobal, kReduce };

struct NetworkMonteCarloOptions {
  McAnswer answer = McAnswer::kGlobal;
  /// For kGlobal: the estimator per draw (initialised from the warm start; the iteration limit
  /// is capped at 30).
  EstimateOptions estimate;
  ReduceOptions reduce;  ///< for kReduce
  std::size_t max_draws = 1000;
  /// > 0: stop starting draws after about this many seconds (but not before min_draws).
  double seconds = 0.0;
  std::size_t min_draws = 10;
  std::uint64_t seed = 1;
  int threads = 0;  ///< 0: the machine's cores, at most 8
  /// Called after each draw with (draws done, draws planned or 0 under a time budget), from one
  /// thread at a time.
  std::function<void(std::size_t, std::size_t)> on_progress;
};

template <class Pose>
struct NetworkMonteCarlo {
  std::vector<Pose> samples;  ///< the AT's mean of every draw that solved
  std::size_t draws = 0;      ///< draws made
  std::size_t failed = 0;     ///< draws whose network did not solve (or did not converge)
  std::string first_failure;  ///< why the first failed draw failed
  double seconds = 0.0;
};

/// `warm` (may be empty): the poses to start every draw's solve from (the undisturbed optimum).
/// An Error for unknown frames or options that allow no draw.
template <class Pose>
Expected<NetworkMonteCarlo<Pose>> network_monte_carlo(const Network<Pose>& network, FrameId from,
                                                      FrameId to,
                                                      const NetworkMonteCarloOptions& options,
                                                      const std::vector<Pose>& warm = {});

/// "412 draws in 3.1 s (5 failed to solve; the first: ...)", for people.
template <class Pose>
std::string draws_summary(const NetworkMonteCarlo<Pose>& run);

}  // namespace atnet::graph
