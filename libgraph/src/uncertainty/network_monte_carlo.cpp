#include "atnet/graph/uncertainty/network_monte_carlo.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <optional>
#include <thread>

#include "atnet/monte_carlo.hpp"

namespace atnet::graph {

template <class Pose>
Expected<NetworkMonteCarlo<Pose>> network_monte_carlo(const Network<Pose>& net, FrameId a,
                                                      FrameId b,
                                                      const NetworkMonteCarloOptions& o,
                                                      const std::vector<Pose>& warm) {
  const int nf = net.frame_count();
  if (a < 0 || a >= nf || b < 0 || b >= nf) return Error{"monte carlo: unknown frame id"};
  if (o.max_draws == 0) return Error{"monte carlo: no draws asked for"};
  if (!warm.empty() && static_cast<int>(warm.size()) != nf)
    return Error{"monte carlo: the warm start does not belong to this network"};
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };

  std::vector<AtSampler<Pose>> samplers;
  samplers.reserve(net.at_count());
  for (const auto& e : net.ats()) samplers.emplace_back(e.at);
  EstimateOptions eo = o.estimate;
  eo.initialisation = Initialisation::kFile;
  eo.max_iterations = std::min(eo.max_iterations, 30);
  eo.on_iteration = nullptr;

  const std::size_t n = o.max_draws;  // under a time budget only a bound: nothing is sized by it
  std::vector<std::pair<std::size_t, Pose>> out;
  std::atomic<std::size_t> next{0}, done{0}, made{0};
  std::atomic<std::size_t> failed{0};
  std::mutex m;
  std::string first_failure;
  std::size_t first_failure_draw = n;
  auto fail = [&](std::size_t k, const std::string& why) {
    ++failed;
    std::lock_guard<std::mutex> lock(m);
    if (k < first_failure_draw) first_failure_draw = k, first_failure = why;
  };
  auto worker = [&]() {
    Network<Pose> copy = net;
    if (!warm.empty())
      for (int f = 0; f < nf; ++f) copy.frames()[f].initial = warm[f];
    for (std::size_t k; (k = next++) < n;) {
      if (o.seconds > 0 && k >= o.min_draws && elapsed() > o.seconds) break;
      Rng rng(o.seed * 0x9E3779B97F4A7C15ULL + k);
      for (int e = 0; e < copy.at_count(); ++e) copy.ats()[e].at.mean = samplers[e].draw(rng);
      ++made;
      std::optional<Pose> sample;
      if (o.answer == McAnswer::kReduce) {
        auto r = reduce(copy, a, b, o.reduce);
        if (r)
          sample = r->at.mean;
        else
          fail(k, r.error().message);
      } else {
        auto e = estimate(copy, eo);
        if (e && e->converged())
          sample = between(e->poses[a], e->poses[b]);
        else
          fail(k, e ? "not converged: " + e->message : e.error().message);
      }
      if (sample) {
        std::lock_guard<std::mutex> lock(m);
        out.emplace_back(k, *sample);
      }
      const std::size_t d = ++done;
      if (o.on_progress) {
        std::lock_guard<std::mutex> lock(m);
        o.on_progress(d, o.seconds > 0 ? 0 : n);
      }
    }
  };
  int threads = o.threads > 0 ? o.threads
                              : std::min(8, static_cast<int>(std::thread::hardware_concurrency()));
  threads = std::max(1, threads);
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();

  NetworkMonteCarlo<Pose> r;
  std::sort(out.begin(), out.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  r.samples.reserve(out.size());
  for (auto& [k, pose] : out) r.samples.push_back(pose);
  r.draws = made;
  r.failed = failed;
  r.first_failure = first_failure;
  r.seconds = elapsed();
  return r;
}

template <class Pose>
std::string draws_summary(const NetworkMonteCarlo<Pose>& r) {
  char seconds[32];
  std::snprintf(seconds, sizeof seconds, "%.3g", r.seconds);
  std::string s = std::to_string(r.draws) + " draws in " + seconds + " s";
  if (r.failed) {
    s += " (" + std::to_string(r.failed) + " failed to solve; the first: " + r.first_failure + ")";
  }
  return s;
}

template std::string draws_summary(const NetworkMonteCarlo<Pose2>&);
template std::string draws_summary(const NetworkMonteCarlo<Pose3>&);
template Expected<NetworkMonteCarlo<Pose2>> network_monte_carlo(const Network<Pose2>&, FrameId,
                                                                FrameId,
                                                                const NetworkMonteCarloOptions&,
                                                                const std::vector<Pose2>&);
template Expected<NetworkMonteCarlo<Pose3>> network_monte_carlo(const Network<Pose3>&, FrameId,
                                                                FrameId,
                                                                const NetworkMonteCarloOptions&,
                                                                const std::vector<Pose3>&);

}  // namespace atnet::graph
