// Networks for Python: atnet.read / atnet.parse → Network; Network.solve → Solution (the global
// estimator, or Ceres); atnet.reduce (Section 5); atnet._solve_file (one file as `atnet solve`
// does it, for atnet.batch).
#include <chrono>
#include <memory>

#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/graph/batch/solution.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/io/json.hpp"
#include "atnet/tasks/solve_file.hpp"
#include "convert.hpp"
#include "objects.hpp"

namespace atnet::python {

namespace {

using graph::FrameId;
struct Solution {
  std::variant<std::shared_ptr<const graph::Solution2>, std::shared_ptr<const graph::Solution3>> s;
  double seconds = 0.0;
  io::Format format = io::Format::kNative;
  std::optional<tasks::OutlierReport> outliers;  // solve(outliers=True): the ATs left out
  std::optional<std::string> calibration;        // solve(calibrate=True): the scales found
};

struct Reduced {
  AT at;
  std::string expression, expression_ascii, kind;
  std::vector<std::string> used, deleted, pruned, steps;
  int series_steps = 0, parallel_steps = 0, delta_y_steps = 0, deletion_rounds = 0;
};

Network of_any(io::AnyNetwork any) {
  return std::visit(
      [](auto& l) {
        using Pose = typename std::decay_t<decltype(l.network)>::PoseType;
        return Network{std::make_shared<const graph::Network<Pose>>(std::move(l.network)),
                       std::move(l.report)};
      },
      any);
}

template <class Pose>
FrameId frame_in(const graph::Network<Pose>& n, const py::handle& name) {
  const std::string s = name_of(name);
  return unwrap(n.frame_named(s));
}

Solution solve(const Network& net, const py::kwargs& kwargs) {
  const tasks::SolveRequest so = solve_options(kwargs);
  return std::visit(
      [&](const auto& n) {
        using Pose = typename std::decay_t<decltype(*n)>::PoseType;
        py::gil_scoped_release unlocked;
        const auto t0 = std::chrono::steady_clock::now();
        auto seconds = [&] {
          return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        };
        // With calibrate=True the network solved is the calibrated copy (the false ATs are the
        // robust solve's below, which gives its own solution of the ones kept).
        const auto [solved, prepared] = prepared_copy(n, so, /*remove_outliers=*/false);
        std::optional<std::string> calibration;
        if (so.calibrate) calibration = prepared.calibration;
        if (so.outliers) {
          // The solution is of the network without the rejected ATs.
          auto r = unwrap(tasks::solve_robust(*solved, so));
          auto report = tasks::outlier_report(*solved, r);
          auto inliers = std::make_shared<const graph::Network<Pose>>(std::move(r.inliers));
          const double t = seconds();
          auto s = unwrap(graph::Solution<Pose>::of(inliers, std::move(r.estimate), so.estimate));
          return Solution{std::make_shared<const graph::Solution<Pose>>(std::move(s)), t,
                          net.report.format, std::move(report), calibration};
        }
        auto e = unwrap(tasks::solve(*solved, so));
        const double t = seconds();
        auto s = unwrap(graph::Solution<Pose>::of(solved, std::move(e), so.estimate));
        return Solution{std::make_shared<const graph::Solution<Pose>>(std::move(s)), t,
                        net.report.format, std::nullopt, calibration};
      },
      net.net);
}

Reduced reduce(const Network& net, const py::handle& from, const py::handle& to,
               const std::string& strategy, const std::vector<std::string>& minimise,
               bool record_steps, const std::string& delta_y_means) {
  graph::ReduceOptions o;
  o.strategy = option_value<graph::ReduceStrategy>("strategy", strategy);
  o.record_steps = record_steps;
  o.consistent_delta_y = option_value<graph::DeltaYMeans>("delta_y_means", delta_y_means) ==
                         graph::DeltaYMeans::kConsistent;
  return std::visit(
      [&](const auto& n) {
        using Pose = typename std::decay_t<decltype(*n)>::PoseType;
        if (!minimise.empty()) o.minimise = unwrap(graph::components_named<Pose>(minimise));
        const FrameId a = frame_in(*n, from), b = frame_in(*n, to);
        graph::Reduction<Pose> r;
        {
          py::gil_scoped_release unlocked;
          r = unwrap(graph::reduce(*n, a, b, o));
        }
        return Reduced{AT{r.at},          r.expression,      r.expression_ascii,
                       graph::word(r.kind), r.used, r.deleted, r.pruned, r.steps,
                       r.series_steps,    r.parallel_steps,  r.delta_y_steps, r.deletion_rounds};
      },
      net.net);
}

// The solution's poses as an N×3 or N×7 array, frames in network order.
template <class Pose>
Eigen::MatrixXd pose_rows(const graph::Solution<Pose>& s) {
  const auto& poses = s.estimate().poses;
  Eigen::MatrixXd out(static_cast<Eigen::Index>(poses.size()), Pose::kDof == 3 ? 3 : 7);
  for (size_t k = 0; k < poses.size(); ++k) {
    const auto m = io::mean_list(poses[k], false);
    for (size_t c = 0; c < m.size(); ++c) out(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(c)) = m[c];
  }
  return out;
}

py::dict solve_file(const std::string& path, const std::optional<std::string>& out, bool force,
                    bool covariances, bool skip_bad, const py::kwargs& kwargs) {
  tasks::SolveFileOptions fo;
  fo.solve = solve_options(kwargs);
  fo.out_dir = out;
  fo.force = force;
  fo.covariances = covariances;
  fo.skip_bad = skip_bad;
  tasks::Outcome o;
  {
    py::gil_scoped_release unlocked;
    Status ready = out ? tasks::prepare_out_dir(*out) : Status{};
    if (ready) {
      o = tasks::solve_file(path, fo);
    } else {
      o.file = path;
      o.error = ready.message();
    }
  }
  // The reader's and the calibration's notes on stderr, as the command line says them.
  auto stderr_write = py::module_::import("sys").attr("stderr").attr("write");
  for (const auto& line : o.notes) stderr_write("atnet: " + line + "\n");
  return py::module_::import("json").attr("loads")(tasks::json_of(o));
}

}  // namespace

void bind_network(py::module_& m) {
  py::class_<Network>(m, "Network", "A network of ATs between named frames, as read from a file")
      .def_property_readonly("dimension", &Network::dimension)
      .def_property_readonly("frames",
                             [](const Network& n) {
                               return std::visit([](const auto& x) { return frame_names(*x); }, n.net);
                             })
      .def_property_readonly("ats",
                             [](const Network& n) {
                               return std::visit([](const auto& x) { return at_names(*x); }, n.net);
                             })
      .def_property_readonly("frame_count",
                             [](const Network& n) {
                               return std::visit([](const auto& x) { return x->frame_count(); }, n.net);
                             })
      .def_property_readonly("at_count",
                             [](const Network& n) {
                               return std::visit([](const auto& x) { return x->at_count(); }, n.net);
                             })
      .def_property_readonly("format", [](const Network& n) { return graph::word(n.report.format); })
      .def_property_readonly("source", [](const Network& n) { return n.report.source; })
      .def_property_readonly("warnings", [](const Network& n) { return n.report.warnings; })
      .def_property_readonly("skipped_ats", [](const Network& n) { return n.report.skipped_ats; })
      .def("solve", &solve,
           "Solves with the global-frame estimator. Keywords are atnet solve's options: backend "
           "(native, ceres), init (auto, file, tree, chordal), algorithm (gn, lm), robust (huber, "
           "cauchy), robust_scale, max_iterations, threads, reference; calibrate=True (groups=...) "
           "calibrates the noise models first (Solution.calibration says the scales); "
           "outliers=True finds the false ATs and solves without them (suspect_odometry=True, "
           "outlier_quantile=P, outlier_noise as the command line's; Solution.outliers lists "
           "them)")
      .def("__repr__", [](const Network& n) {
        return std::visit(
            [&](const auto& x) {
              return "atnet.Network(" + std::to_string(n.dimension()) + "-D, " +
                     std::to_string(x->frame_count()) + " frames, " +
                     std::to_string(x->at_count()) + " ATs, " + graph::word(n.report.format) +
                     ")";
            },
            n.net);
      });

  m.def(
      "read",
      [](const std::string& path, bool skip_bad, bool isotropic) {
        io::ReadOptions o;
        o.skip_bad_ats = skip_bad;
        o.isotropic = isotropic;
        return of_any(unwrap(io::read_network(path, o)));
      },
      py::arg("path"), py::arg("skip_bad") = false, py::arg("isotropic") = false,
      "Reads a g2o, TORO or native network file (the format is detected from its records); "
      "isotropic: each AT's information read as its isotropic reduction, SE-Sync's kappa and "
      "tau (as atnet solve --isotropic reads it)");
  m.def(
      "parse",
      [](const std::string& text, const std::string& source, bool skip_bad) {
        io::ReadOptions o;
        o.skip_bad_ats = skip_bad;
        return of_any(unwrap(io::parse_network(text, source, o)));
      },
      py::arg("text"), py::arg("source") = "<text>", py::arg("skip_bad") = false,
      "Parses the text of a network file; source names it in messages");

  py::class_<Solution>(m, "Solution", "A solved network, asked by frame name")
      .def_property_readonly("chi2", [](const Solution& s) {
        return std::visit([](const auto& x) { return x->chi2(); }, s.s);
      })
      .def_property_readonly("chi2_initial", [](const Solution& s) {
        return std::visit([](const auto& x) { return x->estimate().chi2_initial; }, s.s);
      })
      .def_property_readonly("iterations", [](const Solution& s) {
        return std::visit([](const auto& x) { return x->iterations(); }, s.s);
      })
      .def_property_readonly("converged", [](const Solution& s) {
        return std::visit([](const auto& x) { return x->converged(); }, s.s);
      })
      .def_property_readonly("stop_reason", [](const Solution& s) {
        return std::visit(
            [](const auto& x) { return graph::word(x->estimate().reason); }, s.s);
      })
      .def_property_readonly("initialisation", [](const Solution& s) {
        return std::visit(
            [](const auto& x) { return graph::word(x->estimate().initialisation); },
            s.s);
      })
      .def_property_readonly("seconds", [](const Solution& s) { return s.seconds; })
      .def_property_readonly(
          "outliers",
          [](const Solution& s) { return outliers_list(s.outliers); },
          "solve(outliers=True): the rejected ATs, as dicts {name line from to chi2 threshold} "
          "(the JSON key outliers of atnet solve); None otherwise")
      .def_property_readonly(
          "calibration", [](const Solution& s) { return s.calibration; },
          "solve(calibrate=True): the scales found, as atnet solve --calibrate says them "
          "(\"calibrated: odometry x1.2 loop-closures x0.9\"); None otherwise")
      .def_property_readonly("warnings", [](const Solution& s) {
        return std::visit([](const auto& x) { return x->warnings(); }, s.s);
      })
      .def_property_readonly("frames", [](const Solution& s) {
        return std::visit([](const auto& x) { return frame_names(x->network()); }, s.s);
      })
      .def_property_readonly(
          "poses", [](const Solution& s) { return std::visit([](const auto& x) { return pose_rows(*x); }, s.s); },
          "Every frame's pose, one row per frame in the order of .frames")
      .def(
          "pose",
          [](const Solution& s, const py::handle& frame) {
            return std::visit(
                [&](const auto& x) { return mean_array(unwrap(x->pose(name_of(frame)))); }, s.s);
          },
          py::arg("frame"), "The frame's pose in the reference (global) frame, as an AT's mean")
      .def(
          "covariance",
          [](const Solution& s, const py::handle& frame) {
            const std::string name = name_of(frame);
            return std::visit(
                [&](const auto& x) {
                  py::gil_scoped_release unlocked;
                  return Eigen::MatrixXd(unwrap(x->covariance(name)));
                },
                s.s);
          },
          py::arg("frame"), "The frame's marginal covariance (zero for the reference)")
      .def(
          "relative",
          [](const Solution& s, const py::handle& from, const py::handle& to) {
            const std::string a = name_of(from), b = name_of(to);
            return std::visit(
                [&](const auto& x) {
                  py::gil_scoped_release unlocked;
                  return AT{unwrap(x->relative(a, b))};
                },
                s.s);
          },
          py::arg("frm"), py::arg("to"),
          "The AT of `to` relative to `frm`, with the joint marginal's covariance")
      .def(
          "relative_many",
          [](const Solution& s, const std::vector<std::pair<py::object, py::object>>& pairs) {
            std::vector<std::pair<std::string, std::string>> names;
            for (const auto& [a, b] : pairs) names.emplace_back(name_of(a), name_of(b));
            return std::visit(
                [&](const auto& x) {
                  std::vector<AT> out;
                  py::gil_scoped_release unlocked;
                  for (auto& r : x->relative(names)) out.push_back(AT{unwrap(std::move(r))});
                  return out;
                },
                s.s);
          },
          py::arg("pairs"), "Many (frm, to) pairs at once, sharing the solves")
      .def(
          "certify",
          [](const Solution& s, double tolerance) {
            graph::CertifyOptions o;
            o.tolerance = tolerance;
            const tasks::CertificateReport c = std::visit(
                [&](const auto& x) {
                  py::gil_scoped_release unlocked;
                  return tasks::certificate_report(unwrap(x->certify(o)));
                },
                s.s);
            py::dict d;
            d["certified"] = c.certified;
            d["lambda_min"] = c.lambda_min;
            d["tolerance"] = c.tolerance;
            d["suboptimality_bound"] = c.suboptimality_bound;
            d["seconds"] = c.seconds;
            d["isotropic_cost"] = c.isotropic_cost;
            d["estimate_isotropic_cost"] = c.estimate_isotropic_cost;
            d["rotation_change"] = c.rotation_change;
            d["refine_iterations"] = c.refine_iterations;
            d["refine_converged"] = c.refine_converged;
            d["problem"] = "isotropic";
            d["summary"] = tasks::certificate_line(c);
            return d;
          },
          py::arg("tolerance") = graph::CertifyOptions{}.tolerance,
          "The certificate of global optimality of this solution for the isotropic problem (as "
          "atnet certify: SE-Sync's, each AT's information reduced to one rotational and one "
          "translational weight), as a dict with the keys of atnet certify --json (certified "
          "lambda_min tolerance suboptimality_bound seconds ...) and summary, the line atnet "
          "certify prints")
      .def(
          "write",
          [](const Solution& s, const std::string& path, std::optional<std::string> format,
             bool overwrite) {
            io::Format f = s.format;
            if (format) f = option_value<io::Format>("format", *format);
            std::visit(
                [&](const auto& x) {
                  auto n = x->network();
                  for (int k = 0; k < n.frame_count(); ++k) n.frames()[k].initial = x->estimate().poses[k];
                  unwrap(io::write_file_atomic(path, unwrap(io::write_network(n, f)), overwrite));
                },
                s.s);
          },
          py::arg("path"), py::arg("format") = py::none(), py::arg("overwrite") = false,
          "Writes the network with the solved poses (the input's format unless given); an "
          "existing file is kept unless overwrite")
      .def("__repr__", [](const Solution& s) {
        return std::visit(
            [](const auto& x) {
              return "atnet.Solution(chi2=" + std::to_string(x->chi2()) +
                     ", iterations=" + std::to_string(x->iterations()) +
                     (x->converged() ? ", converged)" : ", not converged)");
            },
            s.s);
      });

  py::class_<Reduced>(m, "Reduction",
                      "The reducer's AT between two frames, with how it was obtained")
      .def_property_readonly("at", [](const Reduced& r) { return r.at; })
      .def_property_readonly("mean", [](const Reduced& r) { return at_mean(r.at); })
      .def_property_readonly("covariance", [](const Reduced& r) { return at_covariance(r.at); })
      .def_readonly("expression", &Reduced::expression)
      .def_readonly("expression_ascii", &Reduced::expression_ascii)
      .def_readonly("kind", &Reduced::kind)
      .def_readonly("used", &Reduced::used)
      .def_readonly("deleted", &Reduced::deleted)
      .def_readonly("pruned", &Reduced::pruned)
      .def_readonly("steps", &Reduced::steps)
      .def_readonly("series_steps", &Reduced::series_steps)
      .def_readonly("parallel_steps", &Reduced::parallel_steps)
      .def_readonly("delta_y_steps", &Reduced::delta_y_steps)
      .def_readonly("deletion_rounds", &Reduced::deletion_rounds)
      .def("__repr__", [](const Reduced& r) {
        return "atnet.Reduction(" + r.kind + ", " + r.expression_ascii.substr(0, 60) + ")";
      });

  m.def("reduce", &reduce, py::arg("network"), py::arg("frm"), py::arg("to"),
        py::arg("strategy") = "auto", py::arg("minimise") = std::vector<std::string>{},
        py::arg("record_steps") = false, py::arg("delta_y_means") = "merged",
        "Reduces the network to the AT of `to` relative to `frm` (Section 5): series and "
        "parallel steps, then (strategy auto) Delta-Y, then deletion; minimise names the "
        "components a deletion minimises (x y theta; x y z rx ry rz); delta_y_means "
        "'consistent' iterates each Delta-Y triangle's sides until they fit together");

  m.def("_solve_option_names", &solve_option_names,
        "The keywords of Network.solve and atnet.batch (atnet solve's options, as Python spells "
        "them)");
  m.def("_solve_flag_names", &solve_flag_names,
        "Those of _solve_option_names that are True or False");
  m.def(
      "_check_solve_options", [](const py::kwargs& kwargs) { solve_options(kwargs); },
      "A TypeError or ValueError (the library's reason) for options atnet solve would refuse");
  m.def("_solve_file", &solve_file, py::arg("path"), py::arg("out") = py::none(),
        py::arg("force") = false, py::arg("covariances") = false, py::arg("skip_bad") = false,
        "One file as `atnet solve --json` solves it (writing into `out` as --out does)");
}

}  // namespace atnet::python
