// Reading logs and reducing networks. Reading reports MB/s; the file comes from ../shared/data
// when present (city10000.g2o), else a synthetic log of the same size is generated in memory.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include "atnet/monte_carlo.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/network_io.hpp"

namespace {

using namespace atnet;

std::string city10000_text() {
  for (const char* dir : {ATNET_SHARED_DATA_DIR, "../shared/data"}) {
    const std::string p = std::string(dir) + "/2d/city10000.g2o";
    if (std::filesystem::exists(p)) return io::read_file(p).value();
  }
  // Synthetic stand-in: 10000 vertices, 20000 edges.
  graph::Network2 n;
  Rng rng(1);
  const AT2 step{Pose2(1.0, 0.0, 0.1), Eigen::Vector3d(0.02, 0.02, 0.01).asDiagonal()};
  for (int i = 0; i < 10000; ++i) n.add_frame(std::to_string(i), Pose2(i, rng.normal(), 0.1 * i));
  for (int i = 1; i < 10000; ++i) n.add_at("", i - 1, i, step).value();
  for (int i = 0; i < 10000; ++i) {  // loop closures to random earlier or later frames
    const int j = static_cast<int>(rng.uniform() * 10000);
    if (j != i) n.add_at("", i, j, step).value();
  }
  return io::write_network(n, io::Format::kG2o).value();
}

void BM_ParseG2o(benchmark::State& state) {
  const std::string text = city10000_text();
  for (auto _ : state) {
    auto r = io::parse_network(text, "city10000.g2o");
    if (!r.ok()) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) *
                          static_cast<int64_t>(text.size()));
  state.counters["MB"] = static_cast<double>(text.size()) / 1e6;
}
BENCHMARK(BM_ParseG2o)->Unit(benchmark::kMillisecond);

// A series-parallel network of n ATs: a chain of n/2 links, each doubled by a parallel AT.
graph::Network2 ladder(int n) {
  graph::Network2 net;
  const AT2 step{Pose2(1.0, 0.0, 0.01), Eigen::Vector3d(0.02, 0.02, 0.001).asDiagonal()};
  net.add_frame("0");
  for (int i = 1; i <= n / 2; ++i) {
    net.add_frame(std::to_string(i));
    net.add_at("a" + std::to_string(i), i - 1, i, step).value();
    net.add_at("b" + std::to_string(i), i - 1, i, step).value();
  }
  return net;
}

void BM_ReduceSeriesParallel(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const graph::Network2 net = ladder(n);
  for (auto _ : state) {
    auto r = graph::reduce(net, 0, n / 2);
    if (!r.ok()) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
  state.SetComplexityN(n);
}
BENCHMARK(BM_ReduceSeriesParallel)
    ->RangeMultiplier(10)
    ->Range(1000, 100000)
    ->Unit(benchmark::kMillisecond)
    ->Complexity();

// k Wheatstone bridges in series, each joined to the next by one AT: no series or parallel step
// applies, and the joining ATs are bridges of the core (blocks of their own), which deletion must
// never take. With strategy delete and the exhaustive search (each bridge's 5 ATs are under its
// limit), every loop-forming AT is tried; the joining ATs are not candidates — a trial without
// one could not finish. (Treating them as candidates costs nothing measurable: such a trial fails
// at its first prune. scripts/mutations.txt cites this benchmark for that.)
graph::Network2 bridges_in_series(int k) {
  graph::Network2 net;
  Rng rng(3);
  auto at = [&] {
    return AT2{Pose2(1.0 + 0.1 * rng.normal(), 0.1 * rng.normal(), 0.05 * rng.normal()),
               Eigen::Vector3d(0.02, 0.03, 0.001).asDiagonal()};
  };
  int last = net.frame_id("0");
  for (int b = 0; b < k; ++b) {
    const std::string p = std::to_string(b);
    const int w = net.frame_id("w" + p), t = net.frame_id("t" + p), u = net.frame_id("u" + p),
              v = net.frame_id("v" + p);
    net.add_at("", last, w, at()).value();  // the joining AT
    for (auto [i, j] : {std::pair{w, t}, {w, u}, {t, u}, {t, v}, {u, v}}) net.add_at("", i, j, at()).value();
    last = v;
  }
  return net;
}

void BM_ReduceDeletionPastBridges(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const graph::Network2 net = bridges_in_series(k);
  graph::ReduceOptions o;
  o.strategy = graph::ReduceStrategy::kDelete;
  const auto to = net.find_frame("v" + std::to_string(k - 1)).value();
  for (auto _ : state) {
    auto r = graph::reduce(net, 0, to, o);
    if (!r.ok()) state.SkipWithError(r.error().message.c_str());
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_ReduceDeletionPastBridges)->Arg(4)->Arg(8)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
