#include "common.hpp"

#include "atnet/angle.hpp"

#include <unistd.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <cstdio>
#include <memory>
#include <variant>


namespace atnet::cli {

void say(const std::string& msg) { std::fprintf(stderr, "atnet: %s\n", msg.c_str()); }

void say_warnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) say("warning: " + w);
}

void print_json_per_file(const std::vector<std::string>& objects) {
  if (objects.size() == 1) {
    std::printf("%s\n", objects[0].c_str());
    return;
  }
  std::string s = "[";
  for (std::size_t k = 0; k < objects.size(); ++k) s += (k ? "," : "") + objects[k];
  std::printf("%s]\n", s.c_str());
}


int usage_error(const std::string& msg, const char* help) {
  say(msg);
  std::fprintf(stderr, "\n%s", help);
  return 2;
}

void report_read(const atnet::io::ReadReport& rep) {
  for (const auto& line : atnet::io::read_notes(rep)) say(line);
}

std::optional<atnet::io::AnyNetwork> load(const std::string& path, bool skip_bad) {
  atnet::io::ReadOptions ro;
  ro.skip_bad_ats = skip_bad;
  auto r = atnet::io::read_network(path, ro);
  if (!r) {
    say(r.error().message);
    return std::nullopt;
  }
  report_read(
      std::visit([](const auto& l) -> const atnet::io::ReadReport& { return l.report; }, r.value()));
  return std::move(r).value();
}

bool read_common(Args& a, Common& c, std::string& error) {
  c.print.degrees = a.flag("degrees");
  c.json = a.flag("json");
  if (auto p = a.number("confidence")) c.print.confidence = *p;
  if (auto m = a.number("max-angle-sigma")) {
    if (!(*m > 0)) return error = "--max-angle-sigma must be a positive angle", false;
    c.trust.max_angle_sigma = c.print.degrees ? atnet::deg_to_rad(*m) : *m;
  }
  if (!a.ok()) {
    error = a.error();
    return false;
  }
  if (!(c.print.confidence > 0.0 && c.print.confidence < 1.0)) {
    error = "--confidence must be a probability in (0, 1)";
    return false;
  }
  return true;
}

std::set<std::string> with_solve_options(std::set<std::string> s) {
  for (const auto& n : atnet::tasks::request_options()) s.insert(n);
  return s;
}

std::set<std::string> with_solve_flags(std::set<std::string> s) {
  for (const auto& n : atnet::tasks::request_flags())
    if (n != "calibrate") s.insert(n);
  return s;
}

std::set<std::string> with_outlier_options(std::set<std::string> s) {
  for (const auto& n : atnet::tasks::outlier_search_options()) s.insert(n);
  return s;
}

bool read_solve_options(Args& a, SolveRequest& s, std::string& error) {
  atnet::tasks::GivenOptions given;
  given.text = [&a](const std::string& name) { return a.option(name); };
  given.flag = [&a](const std::string& name) { return a.flag(name); };
  given.spelled = [](const std::string& name) { return "--" + name; };
  auto r = atnet::tasks::read_solve_request(given);
  if (!r) return error = r.error().message, false;
  s = std::move(r).value();
  if (!a.ok()) return error = a.error(), false;
  return true;
}

template <class Pose>
atnet::Expected<OutlierReport> remove_outliers_in_place(atnet::graph::Network<Pose>& net,
                                                        const SolveRequest& s,
                                                        const std::string& file) {
  auto r = atnet::tasks::remove_outliers(net, s);
  if (!r) return atnet::Error{file + ": --outliers: " + r.error().message};
  for (const auto& line : outlier_lines(file, r.value())) say(line);
  return r;
}

template <class Pose>
std::optional<CalibrateFailure> calibrate_in_place(atnet::graph::Network<Pose>& net,
                                                   const SolveRequest& s, const std::string& file) {
  bool usage = false;
  auto c = atnet::tasks::calibrate_in_place(net, s, &usage);
  if (!c) return CalibrateFailure{file + ": " + c.error().message, usage};
  if (s.calibrate) say(file + ": " + c->summary);
  return std::nullopt;
}

template <class Pose>
RecursiveProgress<Pose> recursive_progress(
    const atnet::graph::Network<Pose>& net,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each) {
  const bool bar = stderr_is_terminal() && net.at_count() >= 2000;
  auto shown = std::make_shared<int>(-1);
  const int total = net.at_count();
  RecursiveProgress<Pose> p;
  p.step = [bar, shown, total, each](atnet::graph::AtId k, const atnet::graph::StepReport& step,
                                     const atnet::graph::RecursiveEstimator<Pose>& r) {
    if (each) each(k, step);
    if (!bar) return;
    const int done = r.network().at_count();
    const int pct = static_cast<int>(100.0 * done / total);
    if (pct != *shown) {
      *shown = pct;
      std::fprintf(stderr, "\rrecursive: %d%% (%d of %d ATs)\033[K", pct, done, total);
    }
  };
  p.done = [shown] {
    if (*shown >= 0) std::fprintf(stderr, "\r\033[K");  // (cleared, as the other progress lines are)
  };
  return p;
}

template <class Pose>
atnet::Expected<atnet::graph::RecursiveEstimator<Pose>> recursive_map(
    const atnet::graph::Network<Pose>& net, const SolveRequest& s, bool finish,
    atnet::graph::ReplayReport* report,
    const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>& each) {
  auto progress = recursive_progress(net, each);
  auto rec = atnet::graph::replay<Pose>(net, s.recursive, progress.step, report);
  progress.done();
  if (!rec) return rec.error();
  if (!finish) return rec;
  if (auto r = rec->relinearise(s.estimate.max_iterations); !r) return r.error();
  return rec;
}

std::vector<std::string> rejected_sensings(const atnet::graph::ReplayReport& report, double gate) {
  std::vector<std::string> out;
  for (const auto& o : report.sensings) {
    if (o.applied) continue;
    std::string s = std::string(o.loop_closure ? "loop closure '" : "sensing '") + o.name + "'" +
                    (o.line ? " (line " + std::to_string(o.line) + ")" : "");
    if (!o.note.empty()) {
      s += ": " + o.note;
    } else {
      s += " rejected: d² " + fmt(o.distance_squared, 4) + " above " + fmt(o.threshold, 4) +
           " (χ² gate at " + fmt(gate, 4) + "); the map is unchanged";
    }
    out.push_back(s);
  }
  return out;
}


#define ATNET_INSTANTIATE(Pose)                                                                   \
  template std::optional<CalibrateFailure> calibrate_in_place(                                  \
      atnet::graph::Network<Pose>&, const SolveRequest&, const std::string&);                   \
  template atnet::Expected<atnet::graph::RecursiveEstimator<Pose>> recursive_map(               \
      const atnet::graph::Network<Pose>&, const SolveRequest&, bool, atnet::graph::ReplayReport*, \
      const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>&);           \
  template RecursiveProgress<Pose> recursive_progress(                                          \
      const atnet::graph::Network<Pose>&,                                                     \
      const std::function<void(atnet::graph::AtId, const atnet::graph::StepReport&)>&);       \
  template atnet::Expected<OutlierReport> remove_outliers_in_place(                              \
      atnet::graph::Network<Pose>&, const SolveRequest&, const std::string&);

ATNET_INSTANTIATE(atnet::Pose2)
ATNET_INSTANTIATE(atnet::Pose3)
#undef ATNET_INSTANTIATE

bool stderr_is_terminal() { return isatty(2) == 1; }

void return_freed_memory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

}  // namespace atnet::cli
