// libFuzzer target: the reducer between every pair of a small network's frames picked by the
// input's first byte, with the default options and with deletion forced early (a tiny exhaustive
// limit). A connected pair must get a finite answer or an error, never a crash, a hang or NaN;
// frames in different components must be an error.
#include <cstdint>
#include <string_view>
#include <variant>

#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/network_io.hpp"

namespace {

template <class Pose>
void run(const atnet::graph::Network<Pose>& net, std::uint8_t pick) {
  using namespace atnet::graph;
  const int n = net.frame_count();
  if (n < 2 || net.at_count() > 120) return;
  const auto comps = net.components();
  const FrameId a = pick % n, b = (pick / 7 + 1 + a) % n;
  if (a == b) return;
  for (int limit : {60, 0}) {
    ReduceOptions o;
    o.exhaustive_deletion_limit = limit;
    auto r = reduce(net, a, b, o);
    if (r && !atnet::is_finite(r->at)) __builtin_trap();
    if (r && comps.of_frame[a] != comps.of_frame[b]) __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  atnet::io::ReadOptions o;
  o.skip_bad_ats = true;
  auto r = atnet::io::parse_network(
      std::string_view(reinterpret_cast<const char*>(data + 1), size - 1), "fuzz", o);
  if (!r) return 0;
  std::visit([&](const auto& l) { run(l.network, data[0]); }, r.value());
  return 0;
}
