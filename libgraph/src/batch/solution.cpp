#include "atnet/graph/batch/solution.hpp"

#include <mutex>
#include <optional>

namespace atnet::graph {

template <class Pose>
struct Solution<Pose>::Lazy {
  std::once_flag once;
  std::optional<Expected<Marginals<Pose>>> marginals;
  // Marginals keeps scratch buffers and its inverse subset is made on first use: queries through
  // one Solution are serialised.
  std::mutex queries;
};

template <class Pose>
Solution<Pose>::Solution(std::shared_ptr<const Network<Pose>> network, Estimate<Pose> estimate,
                         EstimateOptions options)
    : network_(std::move(network)),
      estimate_(std::move(estimate)),
      options_(std::move(options)),
      lazy_(std::make_shared<Lazy>()) {
  options_.on_iteration = nullptr;  // a progress display belongs to the solve, not the queries
  options_.reference = estimate_.reference;
  options_.initialisation = estimate_.initialisation;
}

template <class Pose>
Expected<Solution<Pose>> Solution<Pose>::solve(Network<Pose> network,
                                               const EstimateOptions& options) {
  return solve(std::make_shared<const Network<Pose>>(std::move(network)), options);
}

template <class Pose>
Expected<Solution<Pose>> Solution<Pose>::solve(std::shared_ptr<const Network<Pose>> network,
                                               const EstimateOptions& options) {
  if (!network) return Error{"no network"};
  auto e = graph::estimate(*network, options);
  if (!e) return e.error();
  return Solution(std::move(network), std::move(e).value(), options);
}

template <class Pose>
Expected<Solution<Pose>> Solution<Pose>::of(std::shared_ptr<const Network<Pose>> network,
                                            Estimate<Pose> estimate,
                                            const EstimateOptions& options) {
  if (!network) return Error{"no network"};
  if (static_cast<int>(estimate.poses.size()) != network->frame_count()) {
    return Error{"the estimate has " + std::to_string(estimate.poses.size()) +
                 " poses for a network of " + std::to_string(network->frame_count()) + " frames"};
  }
  return Solution(std::move(network), std::move(estimate), options);
}

template <class Pose>
Expected<Certificate<Pose>> Solution<Pose>::certify(const CertifyOptions& options) const {
  return graph::certify(*network_, estimate_.poses, estimate_.reference.empty() ? 0 : estimate_.reference.front(), options);
}

template <class Pose>
Status Solution<Pose>::check(FrameId f) const {
  if (f < 0 || f >= network_->frame_count()) {
    return Error{"frame id " + std::to_string(f) + " is out of range (the network has " +
                 std::to_string(network_->frame_count()) + " frames)"};
  }
  return {};
}

template <class Pose>
Expected<FrameId> Solution<Pose>::frame(const std::string& name) const {
  return network_->frame_named(name);
}

template <class Pose>
Expected<Pose> Solution<Pose>::pose(FrameId f) const {
  if (Status s = check(f); !s) return Error{s.message()};
  return estimate_.poses[f];
}

template <class Pose>
Expected<Pose> Solution<Pose>::pose(const std::string& name) const {
  auto f = frame(name);
  if (!f) return f.error();
  return pose(f.value());
}

template <class Pose>
Expected<const Marginals<Pose>*> Solution<Pose>::marginals() const {
  std::call_once(lazy_->once, [this] {
    lazy_->marginals.emplace(Marginals<Pose>::compute(*network_, estimate_, options_));
  });
  const auto& m = *lazy_->marginals;
  if (!m) return m.error();
  return &m.value();
}

template <class Pose>
Expected<typename Pose::Covariance> Solution<Pose>::covariance(FrameId f) const {
  if (Status s = check(f); !s) return Error{s.message()};
  auto m = marginals();
  if (!m) return m.error();
  std::lock_guard<std::mutex> lock(lazy_->queries);
  return m.value()->covariance(f);
}

template <class Pose>
Expected<typename Pose::Covariance> Solution<Pose>::covariance(const std::string& name) const {
  auto f = frame(name);
  if (!f) return f.error();
  return covariance(f.value());
}

template <class Pose>
Expected<typename Solution<Pose>::AT> Solution<Pose>::relative(FrameId a, FrameId b) const {
  if (Status s = check(a); !s) return Error{s.message()};
  if (Status s = check(b); !s) return Error{s.message()};
  auto m = marginals();
  if (!m) return m.error();
  std::lock_guard<std::mutex> lock(lazy_->queries);
  return m.value()->relative(a, b);
}

template <class Pose>
Expected<typename Solution<Pose>::AT> Solution<Pose>::relative(const std::string& from,
                                                              const std::string& to) const {
  auto a = frame(from);
  if (!a) return a.error();
  auto b = frame(to);
  if (!b) return b.error();
  return relative(a.value(), b.value());
}

template <class Pose>
std::vector<Expected<typename Solution<Pose>::AT>> Solution<Pose>::relative(
    const std::vector<std::pair<std::string, std::string>>& pairs) const {
  std::vector<Expected<AT>> out(pairs.size(), Error{""});
  std::vector<std::pair<FrameId, FrameId>> ids;
  std::vector<size_t> where;
  for (size_t i = 0; i < pairs.size(); ++i) {
    auto a = frame(pairs[i].first);
    auto b = frame(pairs[i].second);
    if (!a) {
      out[i] = a.error();
    } else if (!b) {
      out[i] = b.error();
    } else {
      ids.emplace_back(a.value(), b.value());
      where.push_back(i);
    }
  }
  if (ids.empty()) return out;
  auto m = marginals();
  if (!m) {
    for (size_t i : where) out[i] = m.error();
    return out;
  }
  std::lock_guard<std::mutex> lock(lazy_->queries);
  auto answers = m.value()->relative(ids);
  for (size_t k = 0; k < where.size(); ++k) out[where[k]] = std::move(answers[k]);
  return out;
}

template <class Pose>
Expected<std::vector<FrameMarginal<Pose>>> Solution<Pose>::frame_marginals() const {
  auto m = marginals();
  if (!m) return m.error();
  std::lock_guard<std::mutex> lock(lazy_->queries);
  return graph::frame_marginals(*network_, estimate_, *m.value());
}

template <class Pose>
std::vector<std::string> Solution<Pose>::warnings(const TrustOptions& trust) const {
  return solution_warnings(*network_, estimate_, trust);
}

template <class Pose>
std::vector<std::string> Solution<Pose>::warnings(const AT& answer, const std::string& what,
                                                  const TrustOptions& trust) const {
  return answer_warnings(answer, what, trust);
}

template class Solution<Pose2>;
template class Solution<Pose3>;

}  // namespace atnet::graph
