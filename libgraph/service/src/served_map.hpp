// Internal to the map service: one map, held solved and as a recursive estimator, behind the
// locks that let many readers and one writer use it at once (map_service.hpp says what each
// request does).
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "atnet/graph/network/network.hpp"
#include "atnet/graph/options.hpp"
#include "atnet/service/journal.hpp"
#include "atnet/service/map_service.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/tasks/answer_json.hpp"

namespace atnet::service::detail {

using FramePairs = std::vector<std::pair<std::string, std::string>>;

class AnyMap {
 public:
  virtual ~AnyMap() = default;
  virtual const std::string& name() const = 0;
  /// A 503 for every request once the map's journal could not be written, else nothing.
  virtual std::optional<Reply> refused_if_broken() const = 0;
  virtual Reply summary() const = 0;
  /// The pairs' ATs: one object (`as_list` false, one pair) or a list, as `atnet query --json`.
  virtual Reply relative(const FramePairs& pairs, bool as_list, graph::QueryMethod method,
                         const tasks::PrintOptions& print) const = 0;
  virtual Reply frames() const = 0;
  /// The reducer's AT of `to` relative to `from`, as `atnet reduce FILE FROM TO --json`.
  virtual Reply reduce(const std::string& from, const std::string& to, graph::ReduceStrategy strategy,
                       bool steps, const tasks::PrintOptions& print) const = 0;
  /// The methods compared for the pair, as `atnet compare FILE FROM TO --json` (a Monte Carlo
  /// run of at most `samples` draws and `seconds`).
  virtual Reply compare(const std::string& from, const std::string& to, std::size_t samples,
                        double seconds, std::uint64_t seed, const tasks::PrintOptions& print) const = 0;
  /// An AT (an object) or several (a list), added in order.
  virtual Reply add(const nlohmann::json& body) = 0;
  virtual Reply solve() const = 0;
  virtual Reply view() const = 0;
};

/// Prepares, replays and solves the network, then replays the journal's records (when given)
/// onto it; the journal then receives the map's additions.
template <class Pose>
Expected<std::unique_ptr<AnyMap>> open_map(const std::string& name, const std::string& file,
                                           graph::Network<Pose> network,
                                           const ServiceOptions& options,
                                           std::optional<Journal::Opened> journal,
                                           const std::function<void(const std::string&)>& note,
                                           bool* usage);

}  // namespace atnet::service::detail
