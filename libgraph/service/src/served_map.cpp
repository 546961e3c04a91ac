#include "served_map.hpp"

#include <chrono>
#include <cmath>
#include <mutex>
#include <set>

#include "at_record.hpp"
#include "atnet/graph/batch/outliers.hpp"
#include "atnet/graph/compare.hpp"
#include "atnet/graph/query.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "atnet/tasks/solve_file.hpp"
#include "atnet/tasks/study_json.hpp"
#include "atnet/top_view.hpp"
#include "reply.hpp"

namespace atnet::service::detail {

namespace {

using graph::FrameId;
using graph::QueryMethod;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The batch solution of one version of the map: immutable once made, shared by the readers.
template <class Pose>
struct Snapshot {
  long version = -1;
  graph::Network<Pose> network;
  std::optional<graph::Estimate<Pose>> estimate;
  std::optional<graph::Marginals<Pose>> marginals;
  std::vector<std::string> warnings;  // the solution's (every global answer carries them)
  std::string failure;                // why it could not be solved (422), else empty
  double seconds = 0.0;
};

template <class Pose>
class ServedMap final : public AnyMap {
 public:
  ServedMap(std::string name, std::string file, const ServiceOptions& options)
      : name_(std::move(name)), file_(std::move(file)), options_(options) {}

  Status start(graph::Network<Pose> network, std::optional<Journal::Opened> journal,
               const std::function<void(const std::string&)>& note, bool* usage);

  const std::string& name() const override { return name_; }
  Reply summary() const override;
  Reply relative(const FramePairs& pairs, bool as_list, QueryMethod method,
                 const tasks::PrintOptions& print) const override;
  Reply frames() const override;
  Reply reduce(const std::string& from, const std::string& to, graph::ReduceStrategy strategy,
               bool steps, const tasks::PrintOptions& print) const override;
  Reply compare(const std::string& from, const std::string& to, std::size_t samples, double seconds,
                std::uint64_t seed, const tasks::PrintOptions& print) const override;
  Reply add(const nlohmann::json& body) override;
  Reply solve() const override;
  Reply view() const override;

 private:
  // One record applied to the live map (under live_): its step as JSON, or an Error (the map
  // unchanged).
  struct Applied {
    bool applied = false;
    std::string json;
  };
  Expected<Applied> apply(AtRecord<Pose>& r);
  // The map's snapshot of the current version, solving it first when it is stale (one solve at
  // a time; readers of a fresh snapshot never wait for it).
  std::shared_ptr<const Snapshot<Pose>> current(bool fresh = false) const;
  std::shared_ptr<const Snapshot<Pose>> make_snapshot(long version, graph::Network<Pose> net) const;
  long version() const {
    std::lock_guard lock(live_);
    return version_;
  }

  const std::string name_, file_;
  const ServiceOptions& options_;
  const graph::TrustOptions trust_{};

  // The live map, under live_: the network (the file's, prepared, and the accepted additions),
  // the recursive estimator over it, what happened to its sensings, the journal.
  mutable std::mutex live_;
  graph::Network<Pose> network_;
  std::optional<graph::RecursiveEstimator<Pose>> recursive_;
  graph::ReplayReport replayed_;
  std::optional<tasks::OutlierReport> outliers_;
  std::optional<Journal> journal_;
  std::string broken_;  // set when an AT was applied but could not be journaled: writes refused
  long version_ = 0;    // accepted additions so far
  int rejected_ = 0;    // additions the gate kept out
  int unnamed_ = 0;

  mutable std::mutex solving_;   // one solve at a time
  mutable std::mutex snapshot_;  // guards the pointer below (not what it points to)
  mutable std::shared_ptr<const Snapshot<Pose>> snap_;
};

template <class Pose>
std::shared_ptr<const Snapshot<Pose>> ServedMap<Pose>::make_snapshot(long version,
                                                                     graph::Network<Pose> net) const {
  const auto t0 = std::chrono::steady_clock::now();
  auto s = std::make_shared<Snapshot<Pose>>();
  s->version = version;
  s->network = std::move(net);
  auto e = tasks::solve(s->network, options_.solve);
  if (!e) {
    s->failure = e.error().message;
  } else {
    s->warnings = graph::solution_warnings(s->network, e.value(), trust_);
    if (!s->network.polar_sensings().empty()) {
      s->warnings.push_back(std::to_string(s->network.polar_sensings().size()) +
                            " range-bearing sensings fix positions only and are not used "
                            "by the global estimator (the recursive method uses them)");
    }
    auto m = graph::Marginals<Pose>::compute(s->network, e.value(), options_.solve.estimate);
    if (!m) {
      s->failure = m.error().message;
    } else {
      s->marginals.emplace(std::move(m).value());
    }
    s->estimate.emplace(std::move(e).value());
  }
  s->seconds = seconds_since(t0);
  return s;
}

template <class Pose>
std::shared_ptr<const Snapshot<Pose>> ServedMap<Pose>::current(bool fresh) const {
  const long want = version();
  if (!fresh) {
    std::lock_guard lock(snapshot_);
    if (snap_ && snap_->version == want) return snap_;
  }
  std::lock_guard solving(solving_);
  if (!fresh) {
    std::lock_guard lock(snapshot_);
    if (snap_ && snap_->version >= want) return snap_;  // solved while this one waited
  }
  long v;
  graph::Network<Pose> copy;
  {
    std::lock_guard lock(live_);
    v = version_;
    copy = network_;
  }
  auto s = make_snapshot(v, std::move(copy));
  std::lock_guard lock(snapshot_);
  snap_ = s;
  return s;
}

template <class Pose>
Status ServedMap<Pose>::start(graph::Network<Pose> network, std::optional<Journal::Opened> journal,
                              const std::function<void(const std::string&)>& note, bool* usage) {
  const auto t0 = std::chrono::steady_clock::now();
  auto prepared = tasks::prepare_in_place(network, options_.solve, true, usage);
  if (!prepared) return Error{file_ + ": " + prepared.error().message};
  if (!prepared->calibration.empty() && note) note(file_ + ": " + prepared->calibration);
  outliers_ = prepared->outliers;
  if (outliers_ && note) {
    for (const auto& l : tasks::outlier_lines(file_, *outliers_)) note(l);
  }
  auto rec = graph::replay<Pose>(network, options_.solve.recursive, {}, &replayed_);
  if (!rec) return Error{file_ + ": " + rec.error().message};
  if (auto r = rec->relinearise(options_.solve.estimate.max_iterations); !r)
    return Error{file_ + ": " + r.error().message};
  recursive_.emplace(std::move(rec).value());
  network_ = std::move(network);
  if (journal) {
    int line = 1;
    int replayed = 0;
    for (const auto& text : journal->records) {
      ++line;
      const std::string where = journal->journal.path() + ":" + std::to_string(line);
      nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
      if (j.is_discarded()) return Error{where + ": not JSON"};
      auto r = read_at_record<Pose>(j, where);
      if (!r) return r.error();
      auto a = apply(*r);
      if (!a) return Error{where + ": " + a.error().message};
      if (!a->applied) {
        return Error{where + ": the AT '" + r->name +
                     "' was accepted when it was journaled but its gate now rejects it (the "
                     "map's file or the gate changed?)"};
      }
      ++replayed;
    }
    if (journal->dropped && note) note(journal->journal.path() + ": " + *journal->dropped);
    if (note && replayed)
      note(file_ + ": " + std::to_string(replayed) + " ATs added from " + journal->journal.path());
    journal_.emplace(std::move(journal->journal));
  }
  // Solved now, so the first question does not wait.
  std::lock_guard lock(snapshot_);
  snap_ = make_snapshot(version_, network_);
  if (note) {
    note(name_ + ": " + std::to_string(network_.frame_count()) + " frames, " +
         std::to_string(network_.at_count()) + " ATs" +
         (snap_->failure.empty() ? "" : " (the batch solve failed: " + snap_->failure + ")") +
         ", ready in " + io::fmt(seconds_since(t0), 3) + " s");
  }
  return {};
}

template <class Pose>
Expected<typename ServedMap<Pose>::Applied> ServedMap<Pose>::apply(AtRecord<Pose>& r) {
  auto& rec = *recursive_;
  const auto a = network_.find_frame(r.from), b = network_.find_frame(r.to);
  if (!a && !b) {
    return Error{"neither '" + r.from + "' nor '" + r.to +
                 "' is a frame of the map: an AT starts or ends at a known frame"};
  }
  if (r.name.empty()) {
    do r.name = "added" + std::to_string(++unnamed_);
    while (network_.find_at(r.name));
  } else if (network_.find_at(r.name)) {
    return Error{"the map already has an AT named '" + r.name + "'"};
  }
  io::Json j;
  j.begin_object().key("name").value(r.name).key("from").value(r.from).key("to").value(r.to);
  bool applied = true;
  if (a && b && r.gate) {
    auto ma = graph::map_frame(rec, r.from);
    if (!ma) return ma.error();
    auto mb = graph::map_frame(rec, r.to);
    if (!mb) return mb.error();
    auto s = rec.sense(*ma, *mb, std::span<const ApproxTransform<Pose>>(&r.at, 1),
                       options_.solve.recursive.gate_probability);
    if (!s) return s.error();
    const GateResult& g = s->merged > 0 ? s->gate : s->each.front();
    applied = s->applied;
    j.key("kind").value("sensing").key("applied").value(applied);
    j.key("d2").value(g.distance_squared).key("threshold").value(g.threshold);
    if (s->step.relinearisations) j.key("detail").value("re-linearised");
    if (!applied) {
      graph::SensingOutcome o;
      o.name = r.name;
      o.distance_squared = g.distance_squared, o.threshold = g.threshold;
      o.note = "";
      replayed_.sensings.push_back(o);
      ++rejected_;
    }
  } else {
    auto s = rec.add(r.name, r.from, r.to, r.at);
    if (!s) return s.error();
    const bool motion = s->kind == graph::StepKind::kMotion;
    j.key("kind").value(motion ? "motion" : "measurement").key("applied").value(true);
    std::string detail = motion ? "new frame" : "";
    if (s->relinearisations) detail += (detail.empty() ? "" : "; ") + std::string("re-linearised");
    j.key("detail").value(detail);
  }
  if (applied) {
    // The batch network: the new frame at the recursive estimate (a start for the next solve).
    if (!a || !b) {
      const std::string& fresh = a ? r.to : r.from;
      auto mf = graph::map_frame(rec, fresh);
      if (!mf) return mf.error();
      auto f = network_.add_frame(fresh, rec.pose(*mf));
      if (!f) return f.error();
    }
    auto e = network_.add_at(r.name, *network_.find_frame(r.from), *network_.find_frame(r.to), r.at);
    if (!e) return e.error();
    ++version_;
  }
  j.key("frames").value(network_.frame_count()).key("ats").value(network_.at_count());
  j.key("version").value(version_);
  return Applied{applied, j.end_object().str()};
}

template <class Pose>
Reply ServedMap<Pose>::add(const nlohmann::json& body) {
  const bool list = body.is_array();
  std::vector<AtRecord<Pose>> records;
  if (list) {
    if (body.empty()) return error_reply(400, "an empty list of ATs");
    for (std::size_t k = 0; k < body.size(); ++k) {
      auto r = read_at_record<Pose>(body[k], "AT " + std::to_string(k + 1) + " of the request");
      if (!r) return error_reply(400, r.error().message);
      records.push_back(std::move(r).value());
    }
  } else {
    auto r = read_at_record<Pose>(body, "the AT");
    if (!r) return error_reply(400, r.error().message);
    records.push_back(std::move(r).value());
  }
  std::lock_guard lock(live_);
  if (!broken_.empty()) return error_reply(503, broken_);
  // Every record is checked against the map (and the ones before it) before any is applied.
  {
    std::set<std::string> frames, names;
    for (std::size_t k = 0; k < records.size(); ++k) {
      const auto& r = records[k];
      const std::string where = list ? "AT " + std::to_string(k + 1) + " of the request: " : "";
      auto known = [&](const std::string& f) { return network_.find_frame(f) || frames.count(f); };
      if (!known(r.from) && !known(r.to)) {
        return error_reply(404, where + "neither '" + r.from + "' nor '" + r.to +
                                    "' is a frame of the map: an AT starts or ends at a known frame");
      }
      if (!r.name.empty() && (network_.find_at(r.name) || !names.insert(r.name).second))
        return error_reply(400, where + "the map already has an AT named '" + r.name + "'");
      frames.insert(r.from), frames.insert(r.to);
    }
  }
  std::string out = list ? "[" : "";
  for (std::size_t k = 0; k < records.size(); ++k) {
    auto a = apply(records[k]);
    if (!a) {
      // (A numerical failure: the estimator put the map back as it was before this AT.)
      return error_reply(422, (list ? "AT " + std::to_string(k + 1) + " of the request: " : "") +
                                  a.error().message +
                                  (k ? "; the " + std::to_string(k) + " before it were added" : ""));
    }
    if (a->applied && journal_) {
      if (Status s = journal_->append(at_record_json(records[k])); !s) {
        broken_ = "the map's journal cannot be written (" + s.message() +
                  "): no more additions are taken";
        return error_reply(500, "the AT '" + records[k].name + "' was added but not journaled: " +
                                    broken_);
      }
    }
    out += (k ? "," : "") + a->json;
  }
  if (list) out += "]";
  return json_reply(out);
}

template <class Pose>
Reply ServedMap<Pose>::relative(const FramePairs& pairs, bool as_list, QueryMethod method,
                                const tasks::PrintOptions& print) const {
  const std::string word = graph::word(method);
  io::Json j;
  if (method == QueryMethod::kRecursive) {
    std::lock_guard lock(live_);
    const auto& rec = *recursive_;
    std::vector<ApproxTransform<Pose>> ats;
    for (const auto& [from, to] : pairs) {
      for (const auto& f : {from, to})
        if (!network_.find_frame(f)) return error_reply(404, file_ + " has no frame named '" + f + "'");
      auto a = graph::map_frame(rec, from);
      if (!a) return error_reply(422, a.error().message);
      auto b = graph::map_frame(rec, to);
      if (!b) return error_reply(422, b.error().message);
      auto r = rec.relative(*a, *b);
      if (!r) return error_reply(422, r.error().message);
      ats.push_back(r.value());
    }
    const auto common = graph::solution_warnings(rec.network(), rec.estimate(), trust_);
    if (as_list) j.begin_array();
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      auto w = common;
      for (auto& x : graph::answer_warnings(ats[k], pairs[k].second + " relative to " + pairs[k].first, trust_))
        w.push_back(std::move(x));
      tasks::json_query_answer(j, file_, pairs[k].first, pairs[k].second, word, ats[k], "", w,
                               print, &replayed_, nullptr);
    }
    if (as_list) j.end_array();
    return json_reply(j.str());
  }
  auto snap = current();
  const auto& net = snap->network;
  std::vector<std::pair<FrameId, FrameId>> ids;
  for (const auto& [from, to] : pairs) {
    const auto a = net.find_frame(from), b = net.find_frame(to);
    if (!a || !b) return error_reply(404, file_ + " has no frame named '" + (a ? to : from) + "'");
    ids.push_back({*a, *b});
  }
  std::vector<ApproxTransform<Pose>> ats;
  std::vector<std::vector<std::string>> warnings;
  std::vector<std::string> expressions(pairs.size());
  if (method == QueryMethod::kGlobal) {
    if (!snap->failure.empty()) return error_reply(422, file_ + ": " + snap->failure);
    auto rs = snap->marginals->relative(ids);
    for (std::size_t k = 0; k < rs.size(); ++k) {
      if (!rs[k]) return error_reply(422, file_ + ": " + rs[k].error().message);
      ats.push_back(rs[k].value());
      auto w = snap->warnings;
      for (auto& x : graph::answer_warnings(ats.back(), pairs[k].second + " relative to " + pairs[k].first, trust_))
        w.push_back(std::move(x));
      warnings.push_back(std::move(w));
    }
  } else {
    graph::QueryOptions<Pose> qo;
    qo.method = method;
    qo.estimate = options_.solve.estimate;
    qo.trust = trust_;
    auto q = graph::query(net, ids, qo);
    if (!q) return error_reply(422, file_ + ": " + q.error().message);
    for (auto& a : q->answers) {
      ats.push_back(a.at);
      warnings.push_back(a.warnings);
    }
    for (std::size_t k = 0; k < pairs.size(); ++k) expressions[k] = q->answers[k].expression;
  }
  if (as_list) j.begin_array();
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    tasks::json_query_answer(j, file_, pairs[k].first, pairs[k].second, word, ats[k], expressions[k],
                             warnings[k], print, nullptr, outliers_ ? &*outliers_ : nullptr);
  }
  if (as_list) j.end_array();
  return json_reply(j.str());
}

template <class Pose>
Reply ServedMap<Pose>::reduce(const std::string& from, const std::string& to,
                              graph::ReduceStrategy strategy, bool steps,
                              const tasks::PrintOptions& print) const {
  auto snap = current();
  const auto& net = snap->network;
  const auto a = net.find_frame(from), b = net.find_frame(to);
  if (!a || !b) return error_reply(404, file_ + " has no frame named '" + (a ? to : from) + "'");
  graph::ReduceOptions ro;
  ro.strategy = strategy;
  ro.record_steps = steps;
  auto r = graph::reduce(net, *a, *b, ro);
  if (!r) return error_reply(422, file_ + ": " + r.error().message);
  const auto warnings = graph::answer_warnings(r->at, to + " relative to " + from, trust_);
  io::Json j;
  tasks::json_reduce_answer(j, file_, from, to, r.value(), warnings, print, strategy, false, steps);
  return json_reply(j.str());
}

template <class Pose>
Reply ServedMap<Pose>::compare(const std::string& from, const std::string& to, std::size_t samples,
                               double seconds, std::uint64_t seed,
                               const tasks::PrintOptions& print) const {
  auto snap = current();
  const auto& net = snap->network;
  const auto a = net.find_frame(from), b = net.find_frame(to);
  if (!a || !b) return error_reply(404, file_ + " has no frame named '" + (a ? to : from) + "'");
  auto eo = tasks::estimate_options(net, options_.solve);
  if (!eo) return error_reply(422, file_ + ": " + eo.error().message);
  graph::CompareOptions<Pose> co;
  co.estimate = eo.value();
  co.recursive = options_.solve.recursive;
  co.trust = trust_;
  co.solve = [this](const graph::Network<Pose>& n, const graph::EstimateOptions&) {
    return tasks::solve(n, options_.solve);
  };
  co.monte_carlo.max_draws = samples;
  co.monte_carlo.seconds = seconds;
  co.monte_carlo.seed = seed;
  auto study = graph::compare(net, *a, *b, co);
  if (!study) return error_reply(422, file_ + ": " + study.error().message);
  io::Json j;
  tasks::json_comparison(j, file_, from, to, study.value(), print, outliers_ ? &*outliers_ : nullptr);
  return json_reply(j.str());
}

template <class Pose>
Reply ServedMap<Pose>::frames() const {
  auto snap = current();
  if (!snap->failure.empty()) return error_reply(422, file_ + ": " + snap->failure);
  auto fm = graph::frame_marginals(snap->network, *snap->estimate, *snap->marginals);
  if (!fm) return error_reply(422, file_ + ": " + fm.error().message);
  io::Json j;
  tasks::json_frame_marginals(j, fm.value());
  return json_reply(j.str());
}

template <class Pose>
Reply ServedMap<Pose>::solve() const {
  auto snap = current(true);  // (solved now, whether or not the map changed)
  if (!snap->failure.empty()) return error_reply(422, file_ + ": " + snap->failure);
  const auto& e = *snap->estimate;
  io::Json j;
  j.begin_object().key("name").value(name_).key("file").value(file_);
  j.key("frames").value(snap->network.frame_count()).key("ats").value(snap->network.at_count());
  j.key("version").value(snap->version).key("iterations").value(e.iterations);
  j.key("chi2_initial").value(e.chi2_initial).key("chi2_final").value(e.chi2_final);
  j.key("converged").value(e.converged());
  j.key("stop_reason").value(graph::word(e.reason));
  tasks::json_warnings(j, snap->warnings);
  j.key("seconds").value(snap->seconds);
  return json_reply(j.end_object().str());
}

template <class Pose>
Reply ServedMap<Pose>::summary() const {
  io::Json j;
  std::lock_guard lock(live_);
  j.begin_object().key("name").value(name_).key("file").value(file_);
  j.key("dimension").value(graph::Network<Pose>::kDimension);
  j.key("frames").value(network_.frame_count()).key("ats").value(network_.at_count());
  j.key("version").value(version_).key("rejected_additions").value(rejected_);
  j.key("chi2_recursive").value(recursive_->chi2());
  j.key("journal").value(journal_ ? journal_->path() : std::string());
  if (outliers_) tasks::json_outliers(j, *outliers_);
  return json_reply(j.end_object().str());
}

template <class Pose>
Reply ServedMap<Pose>::view() const {
  auto snap = current();
  if (!snap->failure.empty()) return error_reply(422, file_ + ": " + snap->failure);
  const auto& net = snap->network;
  const auto& covs = snap->marginals->all_covariances();
  io::Json j;
  j.begin_object().key("name").value(name_).key("file").value(file_);
  j.key("dimension").value(graph::Network<Pose>::kDimension).key("version").value(snap->version);
  // Each frame: [name, x, y (top view), the position's uncertainty (the half major axis of its
  // 90% ellipse relative to the reference frame), heading (3-D: the yaw)].
  j.key("frames").begin_array();
  for (FrameId f = 0; f < net.frame_count(); ++f) {
    const Pose& p = snap->estimate->poses[f];
    const Eigen::Vector2d xy = planar_position(p);
    const double r = position_ellipse(ApproxTransform<Pose>{p, covs[f]}, 0.9).half_major;
    double yaw;
    if constexpr (Pose::kDof == 3) {
      yaw = p.theta();
    } else {
      const Eigen::Matrix3d R = p.q.toRotationMatrix();
      yaw = std::atan2(R(1, 0), R(0, 0));
    }
    j.begin_array().value(net.frame(f).name).value(xy.x()).value(xy.y()).value(r).value(yaw).end_array();
  }
  j.end_array();
  j.key("ats").begin_array();  // [from, to, odometry?]
  for (graph::AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    j.begin_array().value(e.from).value(e.to).value(graph::is_odometry(net, k)).end_array();
  }
  j.end_array();
  j.key("outliers").begin_array();  // the false ATs left out: [from name, to name, AT name]
  if (outliers_) {
    for (const auto& o : outliers_->rejected) j.begin_array().value(o.from).value(o.to).value(o.name).end_array();
  }
  j.end_array();
  j.key("reference").begin_array();
  for (FrameId f : snap->estimate->reference) j.value(net.frame(f).name);
  j.end_array();
  return json_reply(j.end_object().str());
}

}  // namespace

template <class Pose>
Expected<std::unique_ptr<AnyMap>> open_map(const std::string& name, const std::string& file,
                                           graph::Network<Pose> network,
                                           const ServiceOptions& options,
                                           std::optional<Journal::Opened> journal,
                                           const std::function<void(const std::string&)>& note,
                                           bool* usage) {
  auto m = std::make_unique<ServedMap<Pose>>(name, file, options);
  if (Status s = m->start(std::move(network), std::move(journal), note, usage); !s)
    return Error{s.message()};
  return std::unique_ptr<AnyMap>(std::move(m));
}

template Expected<std::unique_ptr<AnyMap>> open_map(const std::string&, const std::string&,
                                                    graph::Network<Pose2>, const ServiceOptions&,
                                                    std::optional<Journal::Opened>,
                                                    const std::function<void(const std::string&)>&,
                                                    bool*);
template Expected<std::unique_ptr<AnyMap>> open_map(const std::string&, const std::string&,
                                                    graph::Network<Pose3>, const ServiceOptions&,
                                                    std::optional<Journal::Opened>,
                                                    const std::function<void(const std::string&)>&,
                                                    bool*);

}  // namespace atnet::service::detail
