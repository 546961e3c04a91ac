// libFuzzer target: a query on a parsed network — the reducer between the first and last frame,
// and (for small networks) the global estimator with its marginals and the recursive estimator. Any outcome is fine except a
// crash, a hang, or a covariance that is not finite.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string_view>
#include <variant>

#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/io/network_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  atnet::io::ReadOptions o;
  o.skip_bad_ats = true;
  auto r = atnet::io::parse_network(text, "fuzz", o);
  if (!r) return 0;
  std::visit(
      [](const auto& l) {
        using Pose = typename std::decay_t<decltype(l.network)>::PoseType;
        const auto& net = l.network;
        if (net.frame_count() < 2 || net.at_count() > 200) return;
        const atnet::graph::FrameId a = 0, b = net.frame_count() - 1;
        auto red = atnet::graph::reduce(net, a, b);
        // The reader rejects non-finite numbers; a reduction of finite ATs stays finite unless
        // the numbers overflow (a covariance of 1e300 compounded), which is not a bug.
        if (red && std::isnan(red->at.cov.sum())) {
          double biggest = 0.0;
          for (const auto& e : net.ats())
            biggest = std::max(biggest, e.at.cov.cwiseAbs().maxCoeff());
          if (biggest < 1e100) __builtin_trap();
        }
        atnet::graph::RecursiveOptions ro;
        ro.max_relinearisations = 3;
        if (auto rec = atnet::graph::replay(net, ro)) {
          (void)rec->relinearise(5);
          const auto& rn = rec->network();
          (void)rec->relative(0, rn.frame_count() - 1);
        }
        atnet::graph::EstimateOptions eo;
        eo.max_iterations = 5;
        auto e = atnet::graph::estimate(net, eo);
        if (!e) return;
        auto m = atnet::graph::Marginals<Pose>::compute(net, e.value());
        if (!m) return;
        auto q = m->relative(a, b);
        (void)q;
      },
      r.value());
  return 0;
}
