#include "served_map.hpp"

#include <atomic>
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
  // A group of records applied to the live map (under live_): one AT, or several gated sensings
  // of one relation (gated each, merged, gated again); each one's step as JSON, or an Error
  // (the map unchanged).
  struct Applied {
    bool applied = false;
    std::string json;
  };
  Expected<std::vector<Applied>> apply(std::vector<AtRecord<Pose>*> group);
  // The request's records in the groups apply() takes, in order.
  std::vector<std::vector<std::size_t>> group_records(const std::vector<AtRecord<Pose>>& records) const;
  // The map's snapshot of the current version, solving it first when it is stale (one solve at
  // a time; readers of a fresh snapshot never wait for it).
  std::shared_ptr<const Snapshot<Pose>> current(bool fresh = false) const;
  std::shared_ptr<const Snapshot<Pose>> make_snapshot(long version, graph::Network<Pose> net) const;
  // The version readers see: published once a request's additions are all applied and
  // journaled, read without live_ (a reader of a fresh snapshot never waits for a writer).
  long version() const { return published_.load(std::memory_order_acquire); }
  // A map whose journal failed answers nothing more (memory would no longer equal the disk).
  std::optional<Reply> refused_if_broken() const override {
    if (!broken_flag_.load(std::memory_order_acquire)) return std::nullopt;
    std::lock_guard lock(live_);
    return error_reply(503, broken_);
  }
  // Whether an AT or range-bearing sensing of the map has this name.
  bool name_taken(const std::string& name) const {
    if (network_.find_at(name)) return true;
    for (const auto& p : network_.polar_sensings())
      if (p.name == name) return true;
    return false;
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
  std::string broken_;  // set when an AT was applied but could not be journaled: all refused
  std::atomic<bool> broken_flag_{false};
  long version_ = 0;    // accepted additions so far
  std::atomic<long> published_{0};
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
      // (a line is one request: a list of groups, each a list of the ATs accepted together)
      if (!j.is_array() || j.empty()) return Error{where + ": not a list of groups of ATs"};
      for (const auto& g : j) {
        if (!g.is_array() || g.empty()) return Error{where + ": not a list of groups of ATs"};
        std::vector<AtRecord<Pose>> records;
        for (const auto& item : g) {
          auto r = read_at_record<Pose>(item, where);
          if (!r) return r.error();
          if (r->name.empty()) return Error{where + ": a journaled AT without a name"};
          records.push_back(std::move(r).value());
        }
        std::vector<AtRecord<Pose>*> group;
        for (auto& r : records) group.push_back(&r);
        auto a = apply(group);
        if (!a) return Error{where + ": " + a.error().message};
        for (std::size_t k = 0; k < a->size(); ++k) {
          if (!(*a)[k].applied) {
            return Error{where + ": the AT '" + records[k].name +
                         "' was accepted when it was journaled but its gate now rejects it (the "
                         "map's file or the gate changed?)"};
          }
        }
        replayed += static_cast<int>(records.size());
        // (names the service gave keep the next ones from repeating them)
        for (const auto& r : records) {
          if (r.name.rfind("added", 0) == 0) {
            const std::string digits = r.name.substr(5);
            if (!digits.empty() && digits.size() < 9 &&
                digits.find_first_not_of("0123456789") == std::string::npos)
              unnamed_ = std::max(unnamed_, std::stoi(digits));
          }
        }
      }
    }
    if (journal->dropped && note) note(journal->journal.path() + ": " + *journal->dropped);
    if (note && replayed)
      note(file_ + ": " + std::to_string(replayed) + " ATs added from " + journal->journal.path());
    journal_.emplace(std::move(journal->journal));
  }
  // Solved now, so the first question does not wait.
  published_.store(version_, std::memory_order_release);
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
Expected<std::vector<typename ServedMap<Pose>::Applied>> ServedMap<Pose>::apply(
    std::vector<AtRecord<Pose>*> group) {
  auto& rec = *recursive_;
  if (group.empty()) return std::vector<Applied>{};
  for (auto* r : group) {
    if (r->name.empty() || name_taken(r->name))  // (add() names them and checks beforehand)
      return Error{"the map already has an AT named '" + r->name + "'"};
  }
  const AtRecord<Pose>& first = *group.front();
  const auto a = network_.find_frame(first.from), b = network_.find_frame(first.to);
  if (!a && !b) {
    return Error{"neither '" + first.from + "' nor '" + first.to +
                 "' is a frame of the map: an AT starts or ends at a known frame"};
  }
  if (first.polar && !(a && b)) {
    return Error{"a range-bearing sensing is between frames of the map ('" + (a ? first.to : first.from) +
                 "' is not one): it fixes a position only, so it cannot bring a frame in"};
  }
  std::vector<io::Json> out(group.size());
  std::vector<bool> applied(group.size(), true);
  for (std::size_t k = 0; k < group.size(); ++k) {
    out[k].begin_object().key("name").value(group[k]->name).key("from").value(group[k]->from);
    out[k].key("to").value(group[k]->to);
  }
  const char* sensing_kind = first.polar ? "range-bearing sensing" : "sensing";
  if (a && b && first.gate) {
    // Section 6.2: each sensing of the relation gated against the prediction, those that pass
    // merged, the merge gated again; the map is updated only if it passes.
    auto ma = graph::map_frame(rec, first.from);
    if (!ma) return ma.error();
    auto mb = graph::map_frame(rec, first.to);
    if (!mb) return mb.error();
    const double gate = options_.solve.recursive.gate_probability;
    Expected<graph::SensingReport<Pose>> s = Error{""};
    if (first.polar) {
      std::vector<graph::PolarSensing> z;
      for (auto* r : group) z.push_back({r->z, r->z_cov});
      s = rec.sense_polar(*ma, *mb, z, gate);
    } else {
      std::vector<ApproxTransform<Pose>> z;
      for (auto* r : group) z.push_back(r->at);
      s = rec.sense(*ma, *mb, z, gate);
    }
    if (!s) return s.error();
    for (std::size_t k = 0; k < group.size(); ++k) {
      const GateResult& g = k < s->each.size() ? s->each[k] : s->gate;
      applied[k] = s->applied && g.accepted;
      out[k].key("kind").value(sensing_kind).key("applied").value(applied[k]);
      out[k].key("d2").value(g.distance_squared).key("threshold").value(g.threshold);
      if (group.size() > 1) out[k].key("merged").value(s->merged);
      std::string note;
      if (g.accepted && !s->applied) {
        note = s->merged > 1 ? "the sensings of this relation disagree with each other (χ² " +
                                   io::fmt(s->agreement.distance_squared, 4) + " above " +
                                   io::fmt(s->agreement.threshold, 4) + "): all rejected"
                             : "the merged sensing failed its gate";
      }
      if (!note.empty()) out[k].key("note").value(note);
      if (applied[k] && s->step.relinearisations) out[k].key("detail").value("re-linearised");
      if (!applied[k]) {
        graph::SensingOutcome o;
        o.name = group[k]->name;
        o.polar = first.polar;
        o.merged = std::max(1, s->merged);
        o.distance_squared = g.distance_squared, o.threshold = g.threshold;
        o.note = note;
        replayed_.sensings.push_back(o);
        ++rejected_;
      }
    }
  } else if (first.polar) {
    auto ma = graph::map_frame(rec, first.from);
    if (!ma) return ma.error();
    auto mb = graph::map_frame(rec, first.to);
    if (!mb) return mb.error();
    auto step = rec.add_polar(*ma, *mb, graph::PolarSensing{first.z, first.z_cov});
    if (!step) return step.error();
    out[0].key("kind").value(sensing_kind).key("applied").value(true);
    out[0].key("detail").value(step->relinearisations ? "ungated; re-linearised" : "ungated");
  } else {
    auto step = rec.add(first.name, first.from, first.to, first.at);
    if (!step) return step.error();
    const bool motion = step->kind == graph::StepKind::kMotion;
    out[0].key("kind").value(motion ? "motion" : "measurement").key("applied").value(true);
    std::string detail = motion ? "new frame" : "";
    if (step->relinearisations) detail += (detail.empty() ? "" : "; ") + std::string("re-linearised");
    out[0].key("detail").value(detail);
  }
  // The batch network: what was applied (a new frame at the recursive estimate, a start for the
  // next solve; a range-bearing sensing among its polar records, which the batch estimator
  // does not use and says so).
  for (std::size_t k = 0; k < group.size(); ++k) {
    if (!applied[k]) continue;
    const AtRecord<Pose>& r = *group[k];
    if (!a || !b) {
      const std::string& fresh = a ? r.to : r.from;
      auto mf = graph::map_frame(rec, fresh);
      if (!mf) return mf.error();
      auto f = network_.add_frame(fresh, rec.pose(*mf));
      if (!f) return f.error();
    }
    const graph::FrameId from = *network_.find_frame(r.from), to = *network_.find_frame(r.to);
    if (r.polar) {
      graph::PolarRecord p;
      p.name = r.name, p.from = from, p.to = to, p.z = r.z, p.cov = r.z_cov;
      p.after_ats = network_.at_count();
      network_.polar_sensings().push_back(p);
    } else {
      auto e = network_.add_at(r.name, from, to, r.at);
      if (!e) return e.error();
    }
    ++version_;
  }
  std::vector<Applied> done;
  for (std::size_t k = 0; k < group.size(); ++k) {
    out[k].key("frames").value(network_.frame_count()).key("ats").value(network_.at_count());
    out[k].key("version").value(version_);
    done.push_back({applied[k], out[k].end_object().str()});
  }
  return done;
}

template <class Pose>
std::vector<std::vector<std::size_t>> ServedMap<Pose>::group_records(
    const std::vector<AtRecord<Pose>>& records) const {
  // Consecutive gated sensings of one relation between frames already in the map (or brought in
  // by the records before them) go through the gate together, as the paper merges them.
  std::vector<std::vector<std::size_t>> out;
  std::set<std::string> known;
  auto is_known = [&](const std::string& f) {
    return network_.find_frame(f).has_value() || known.count(f) > 0;
  };
  bool last_sensing = false;
  for (std::size_t k = 0; k < records.size(); ++k) {
    const auto& r = records[k];
    const bool sensing = r.gate && is_known(r.from) && is_known(r.to);
    if (sensing && last_sensing) {
      const auto& prev = records[out.back().back()];
      if (prev.from == r.from && prev.to == r.to && prev.polar == r.polar) {
        out.back().push_back(k);
        continue;
      }
    }
    out.push_back({k});
    last_sensing = sensing;
    known.insert(r.from), known.insert(r.to);
  }
  return out;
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
  // Every record is checked against the map (and the ones before it), and the unnamed ones
  // named, before any is applied: a refused request changes nothing, not even the names the
  // next ones get.
  int unnamed = unnamed_;
  {
    std::set<std::string> frames, names;
    for (std::size_t k = 0; k < records.size(); ++k) {
      const auto& r = records[k];
      if (!r.name.empty() && (name_taken(r.name) || !names.insert(r.name).second)) {
        return error_reply(400, (list ? "AT " + std::to_string(k + 1) + " of the request: " : "") +
                                    "the map already has an AT named '" + r.name + "'");
      }
    }
    for (std::size_t k = 0; k < records.size(); ++k) {
      auto& r = records[k];
      const std::string where = list ? "AT " + std::to_string(k + 1) + " of the request: " : "";
      auto known = [&](const std::string& f) { return network_.find_frame(f) || frames.count(f); };
      if (!known(r.from) && !known(r.to)) {
        return error_reply(404, where + "neither '" + r.from + "' nor '" + r.to +
                                    "' is a frame of the map: an AT starts or ends at a known frame");
      }
      if (r.polar && !(known(r.from) && known(r.to))) {
        return error_reply(404, where + "a range-bearing sensing is between frames of the map ('" +
                                    (known(r.from) ? r.to : r.from) + "' is not one)");
      }
      if (recursive_->linear()) {
        return error_reply(400, where + "this map has no angular error (its rotations are exactly "
                                        "known): it takes no AT with a rotation's variance, nor a "
                                        "range-bearing sensing");
      }
      if (r.name.empty()) {
        do r.name = "added" + std::to_string(++unnamed);
        while (name_taken(r.name) || names.count(r.name));
        names.insert(r.name);
      }
      frames.insert(r.from), frames.insert(r.to);
    }
  }
  unnamed_ = unnamed;
  std::string out = list ? "[" : "";
  std::size_t done = 0;
  std::vector<std::string> journaled;  // the request's applied groups, one line for all
  std::optional<Reply> failure;
  for (const auto& g : group_records(records)) {
    std::vector<AtRecord<Pose>*> group;
    for (std::size_t k : g) group.push_back(&records[k]);
    auto a = apply(group);
    if (!a) {
      // (A numerical failure: the estimator put the map back as it was before this group; the
      // groups before it stay, and are journaled below.)
      failure = error_reply(422, (list ? "AT " + std::to_string(g.front() + 1) + " of the request: " : "") +
                                     a.error().message +
                                     (done ? "; the " + std::to_string(done) + " before it were taken" : ""));
      break;
    }
    std::string kept;
    for (std::size_t i = 0; i < g.size(); ++i)
      if ((*a)[i].applied) kept += (kept.empty() ? "" : ",") + at_record_json(records[g[i]]);
    if (!kept.empty()) journaled.push_back("[" + kept + "]");
    for (const auto& x : *a) out += (done++ ? "," : "") + x.json;
  }
  // The journal: one line per request (a list of its groups, each a list of the ATs accepted
  // together), on disk before the reply; a crash before it leaves none of the request.
  if (journal_ && !journaled.empty()) {
    std::string line = "[";
    for (std::size_t i = 0; i < journaled.size(); ++i) line += (i ? "," : "") + journaled[i];
    line += "]";
    if (Status st = journal_->append(line); !st) {
      broken_ = "the map's journal cannot be written (" + st.message() +
                "): the map answers nothing more, as what it holds would not survive a restart; "
                "restart the service once the disk is fixed";
      broken_flag_.store(true, std::memory_order_release);
      return error_reply(500, "the request's ATs were applied but not journaled: " + broken_);
    }
  }
  published_.store(version_, std::memory_order_release);
  if (failure) return *failure;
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
  // 90% ellipse relative to the reference frame), heading (3-D: the yaw, then the rotation's
  // quaternion qx qy qz qw)].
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
    j.begin_array().value(net.frame(f).name).value(xy.x()).value(xy.y()).value(r).value(yaw);
    if constexpr (Pose::kDof == 6) j.value(p.q.x()).value(p.q.y()).value(p.q.z()).value(p.q.w());
    j.end_array();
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
