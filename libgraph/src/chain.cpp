#include "atnet/graph/chain.hpp"

#include "atnet/unscented.hpp"

namespace atnet::graph {

template <class Pose>
Status check_path(const Network<Pose>& net, const std::vector<FrameId>& path,
                  const std::vector<AtId>& sensed) {
  if (path.size() < 2) return Error{"a path needs at least two frames"};
  for (FrameId f : path)
    if (f < 0 || f >= net.frame_count()) return Error{"path: frame id out of range"};
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    bool any = false;
    for (const auto& e : net.ats())
      any = any || (e.from == path[i] && e.to == path[i + 1]) ||
            (e.from == path[i + 1] && e.to == path[i]);
    if (!any) {
      return Error{"no AT between '" + net.frame(path[i]).name + "' and '" +
                   net.frame(path[i + 1]).name + "'"};
    }
  }
  for (AtId k : sensed) {
    if (k < 0 || k >= net.at_count()) return Error{"path: AT id out of range"};
    const auto& e = net.at(k);
    const bool along = e.from == path.front() && e.to == path.back();
    const bool back = e.from == path.back() && e.to == path.front();
    if (!along && !back) {
      return Error{"AT '" + e.name + "' is not between '" + net.frame(path.front()).name +
                   "' and '" + net.frame(path.back()).name + "'"};
    }
  }
  return {};
}

template <class Pose>
Expected<PathResult<Pose>> compound_path(const Network<Pose>& net, const std::vector<FrameId>& path,
                                         const std::vector<AtId>& sensed, ChainMethod method,
                                         const TrustOptions& trust) {
  if (Status s = check_path(net, path, sensed); !s) return Error{s.message()};
  const bool unscented = method == ChainMethod::kUnscented;
  PathResult<Pose> out;
  // For the unscented transform: the links as it takes them (an AT of the file, reversed inside
  // the transform, or a merge of parallel ones) and the reversal flags.
  std::vector<ApproxTransform<Pose>> links;
  std::vector<bool> reversed;
  ApproxTransform<Pose> total;  // the first frame relative to itself: exact identity
  std::string expr;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    // The ATs between the two frames, oriented path[i] → path[i+1].
    std::vector<ApproxTransform<Pose>> parallel;
    std::string step;
    bool last_reversed = false;
    for (const auto& e : net.ats()) {
      const bool along = e.from == path[i] && e.to == path[i + 1];
      const bool back = e.from == path[i + 1] && e.to == path[i];
      if (!along && !back) continue;
      parallel.push_back(along ? e.at : reverse(e.at));
      step += (step.empty() ? "" : " \u2297 ") + e.name + (back ? "^R" : "");
      last_reversed = back;
    }
    auto link = merge_all<Pose>(parallel);
    if (!link) return Error{link.error().message};
    if (parallel.size() > 1) step = "(" + step + ")";
    expr += (expr.empty() ? "" : " \u2295 ") + step;
    if (parallel.size() == 1 && last_reversed) {
      links.push_back(reverse(link.value()));  // the file's AT; reversed in the transform
      reversed.push_back(true);
    } else {
      links.push_back(link.value());
      reversed.push_back(false);
    }
    auto compounded = finite_or_error(
        unscented ? unscented_compound_chain<Pose>(links, {}, reversed) : compound(total, link.value()),
        "compounding " + expr);
    if (!compounded) return Error{compounded.error().message};
    total = compounded.value();
    out.steps.push_back({path[i + 1], expr, total});
  }
  for (AtId k : sensed) {
    const auto& e = net.at(k);
    PathMerge<Pose> m;
    const bool back = !(e.from == path.front() && e.to == path.back());
    m.sensed_name = e.name + (back ? "^R" : "");
    m.sensed = back ? reverse(e.at) : e.at;
    auto merged = merge(total, m.sensed);
    if (!merged) return Error{merged.error().message};
    const std::string before = expr.find(' ') == std::string::npos ? expr : "(" + expr + ")";
    expr = before + " \u2297 " + m.sensed_name;
    m.expression = expr;
    m.merged = merged.value();
    total = m.merged;
    out.merges.push_back(std::move(m));
  }
  out.expression = expr;
  out.at = total;
  out.warnings = answer_warnings(total, net.frame(path.back()).name + " relative to " +
                                            net.frame(path.front()).name,
                                 trust);
  return out;
}

#define ATNET_INSTANTIATE(Pose)                                                                \
  template Status check_path(const Network<Pose>&, const std::vector<FrameId>&,              \
                             const std::vector<AtId>&);                                      \
  template Expected<PathResult<Pose>> compound_path(const Network<Pose>&,                    \
                                                    const std::vector<FrameId>&,             \
                                                    const std::vector<AtId>&, ChainMethod,   \
                                                    const TrustOptions&);
ATNET_INSTANTIATE(Pose2)
ATNET_INSTANTIATE(Pose3)
#undef ATNET_INSTANTIATE

}  // namespace atnet::graph
