// libFuzzer target: the recursive estimator fed one AT at a time, in file order, from the file's
// first frame. After every accepted AT the newest frame's AT relative to the reference must be
// finite or an error; a refused AT must leave the map as it was (frame and AT counts, poses);
// then a sensing of the last AT's relation goes through the χ² gate. Any other outcome than a
// crash, a hang or a non-finite answer is fine.
#include <cstdint>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/io/network_io.hpp"

namespace {

// A refused AT leaves the map as it was: the same ATs and linearisation point, the factor
// rebuilt from them (a fresh elimination order), so the poses are equal to rounding.
template <class Pose>
bool same_pose(const Pose& a, const Pose& b) {
  const auto d = minus(a, b);
  if constexpr (Pose::kDof == 3) {
    return d.norm() <= 1e-6 * (1.0 + a.vector().norm());
  } else {
    return d.norm() <= 1e-6 * (1.0 + a.t.norm());
  }
}

template <class Pose>
void run(const atnet::graph::Network<Pose>& net) {
  using namespace atnet::graph;
  if (net.frame_count() < 2 || net.at_count() == 0 || net.at_count() > 300) return;
  RecursiveOptions o;
  o.relinearise_interval = 3;
  o.relinearise_threshold = 0.05;
  RecursiveEstimator<Pose> map(o);
  const auto& first = net.frame(net.at(0).from);
  if (!map.start(first.name, first.initial.value_or(Pose()))) return;
  for (const auto& e : net.ats()) {
    const int frames = map.network().frame_count(), ats = map.network().at_count();
    const std::vector<Pose> before = map.poses();
    auto step = map.add(e.name, net.frame(e.from).name, net.frame(e.to).name, e.at, e.file_noise);
    if (!step) {
      // Refused: the map is exactly as it was.
      if (map.network().frame_count() != frames || map.network().at_count() != ats) __builtin_trap();
      const std::vector<Pose> after = map.poses();
      for (std::size_t k = 0; k < before.size(); ++k)
        if (!same_pose(before[k], after[k])) __builtin_trap();
      continue;
    }
    const FrameId newest = map.network().frame_count() - 1;
    if (auto r = map.relative(map.reference(), newest); r && !atnet::is_finite(r.value()))
      __builtin_trap();
  }
  const auto& last = net.ats().back();
  const auto& rn = map.network();
  auto from = rn.find_frame(net.frame(last.from).name), to = rn.find_frame(net.frame(last.to).name);
  if (from && to) {
    const atnet::ApproxTransform<Pose> sensing[] = {last.at, last.at};
    (void)map.sense(*from, *to, sensing, 0.99);
  }
  if (auto n = map.relinearise(5); n) {
    for (const Pose& p : map.poses())
      if (!atnet::is_finite(p)) __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  atnet::io::ReadOptions o;
  o.skip_bad_ats = true;
  auto r = atnet::io::parse_network(std::string_view(reinterpret_cast<const char*>(data), size),
                                    "fuzz", o);
  if (!r) return 0;
  std::visit([](const auto& l) { run(l.network); }, r.value());
  return 0;
}
