#include "atnet/tasks/solve_file.hpp"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <variant>

#include "atnet/graph/options.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/tasks/answer_json.hpp"
#include "atnet/graph/uncertainty/trust.hpp"
#include "atnet/io/network_io.hpp"

namespace atnet::tasks {

using atnet::graph::Estimate;
using atnet::graph::Network;

void json_outliers(io::Json& j, const OutlierReport& report) {
  j.key("outliers").begin_array();
  for (const auto& o : report.rejected) {
    j.begin_object().key("name").value(o.name).key("line").value(o.line);
    j.key("from").value(o.from).key("to").value(o.to);
    j.key("chi2").value(o.chi2).key("threshold").value(o.threshold).end_object();
  }
  j.end_array();
}

template <class Pose>
CertificateReport certificate_report(const graph::Certificate<Pose>& c) {
  CertificateReport r;
  r.certified = c.certified;
  r.lambda_min = c.lambda_min;
  r.tolerance = c.tolerance;
  r.suboptimality_bound = c.suboptimality_bound;
  r.seconds = c.seconds;
  r.isotropic_cost = c.isotropic_cost;
  r.estimate_isotropic_cost = c.estimate_isotropic_cost;
  r.rotation_change = c.rotation_change;
  r.refine_iterations = c.refine_iterations;
  r.refine_converged = c.refine_converged;
  return r;
}
template CertificateReport certificate_report(const graph::Certificate<Pose2>&);
template CertificateReport certificate_report(const graph::Certificate<Pose3>&);

namespace {
std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3g", v);
  return b;
}
}  // namespace

std::string certificate_line(const CertificateReport& c) {
  if (c.certified) {
    return "certified global optimum of the isotropic problem (lambda_min(S) " + num(c.lambda_min) +
           " >= -" + num(c.tolerance) + ", suboptimality <= " + num(c.suboptimality_bound) +
           "; its rotations within " + num(c.rotation_change) + " rad of the answer's)";
  }
  return "not certified: the answer may be a local minimum (lambda_min(S) " + num(c.lambda_min) +
         " < -" + num(c.tolerance) + "; the bound: at most " + num(c.suboptimality_bound) +
         " above the isotropic problem's optimum" +
         (c.refine_converged ? "" : ", and the refinement to its critical point did not converge") +
         ")";
}

void json_certificate_keys(io::Json& j, const CertificateReport& c) {
  j.key("certified").value(c.certified).key("lambda_min").value(c.lambda_min);
  j.key("tolerance").value(c.tolerance).key("suboptimality_bound").value(c.suboptimality_bound);
  j.key("seconds").value(c.seconds).key("isotropic_cost").value(c.isotropic_cost);
  j.key("estimate_isotropic_cost").value(c.estimate_isotropic_cost);
  j.key("rotation_change").value(c.rotation_change);
  j.key("refine_iterations").value(c.refine_iterations);
  j.key("refine_converged").value(c.refine_converged).key("problem").value("isotropic");
}

std::string json_of(const Outcome& o) {
  io::Json j;
  j.begin_object().key("file").value(o.file);
  if (!o.ok) {
    j.key("error").value(o.error).end_object();
    return j.str();
  }
  j.key("frames").value(o.frames).key("ats").value(o.ats).key("iterations").value(o.iterations);
  j.key("chi2_initial").value(o.chi2_initial).key("chi2_final").value(o.chi2_final);
  j.key("converged").value(o.converged).key("stop_reason").value(o.reason);
  j.key("warnings").begin_array();
  for (const auto& w : o.warnings) j.value(w);
  j.end_array();
  j.key("seconds").value(o.seconds);
  if (o.outliers) json_outliers(j, *o.outliers);
  if (o.certificate) {
    j.key("certificate").begin_object();
    json_certificate_keys(j, *o.certificate);
    j.end_object();
  } else if (!o.certificate_error.empty()) {
    j.key("certificate").begin_object().key("error").value(o.certificate_error).end_object();
  }
  if (!o.frames_json.empty()) j.key("marginals").raw(o.frames_json);  // last: it can be long
  j.end_object();
  return j.str();
}

namespace {

template <class Pose>
Network<Pose> with_poses(const Network<Pose>& net, const Estimate<Pose>& e) {
  Network<Pose> out = net;
  for (int f = 0; f < out.frame_count(); ++f) out.frames()[f].initial = e.poses[f];
  return out;
}

// [{"frame", "pose" (as a query's mean), "covariance"}, ...] for every frame.
template <class Pose>
atnet::Expected<std::string> frames_json(const Network<Pose>& net,
                                         const atnet::graph::Estimate<Pose>& e,
                                         const graph::EstimateOptions& eo) {
  auto fm = atnet::graph::frame_marginals(net, e, eo);
  if (!fm) return fm.error();
  io::Json j;
  json_frame_marginals(j, fm.value());
  return j.str();
}

}  // namespace

Outcome solve_file(const std::string& file, const SolveFileOptions& options) {
  const SolveRequest& so = options.solve;
  const auto& out_dir = options.out_dir;
  const bool force = options.force;
  Outcome o;
  o.file = file;
  atnet::io::ReadOptions ro;
  ro.skip_bad_ats = options.skip_bad;
  ro.isotropic = options.isotropic;
  auto r = atnet::io::read_network(file, ro);
  if (!r) {
    o.error = r.error().message;
    o.input_error = true;
    return o;
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::visit(
      [&](auto& l) {
        using Pose = typename std::decay_t<decltype(l.network)>::PoseType;
        o.notes = io::read_notes(l.report);
        bool usage = false;
        auto calibrated = calibrate_in_place(l.network, so, &usage);
        if (!calibrated) {
          o.error = file + ": " + calibrated.error().message;
          o.input_error = usage;
          return;
        }
        if (so.calibrate) o.notes.push_back(file + ": " + calibrated->summary);
        o.frames = l.network.frame_count();
        o.ats = l.network.at_count();
        auto eo = estimate_options(l.network, so);
        if (!eo) {
          o.error = file + ": " + eo.error().message;
          o.input_error = true;  // bad usage for this file, not a failed computation
          return;
        }
        // With --outliers the robust solve's answer, and from here on the network is the one
        // without the rejected ATs (its marginals, its written file).
        atnet::Expected<Estimate<Pose>> e = atnet::Error{""};
        if (so.outliers) {
          auto robust = solve_robust(l.network, so);
          if (robust) {
            o.outliers = outlier_report(l.network, robust.value());
            l.network = std::move(robust->inliers);
            e = std::move(robust->estimate);
          } else {
            e = robust.error();
          }
        } else {
          e = solve(l.network, so);
        }
        const auto& net = l.network;
        if (e && options.isotropic) {
          // The answer is the isotropic problem's certified optimum, reached from the solve's.
          auto c = atnet::graph::certified_optimum(
              net, e->poses, e->reference.empty() ? 0 : e->reference.front(), options.certificate);
          if (!c) {
            e = atnet::Error{"isotropic: " + c.error().message};
          } else {
            e->poses = c->isotropic_poses;
            e->chi2_final = atnet::graph::chi2(net, e->poses);
            o.certificate = certificate_report(c.value());
            o.notes.push_back(file + ": isotropic: every AT's information reduced to kappa and tau "
                              "(SE-Sync's); the answer is the isotropic problem's optimum");
          }
        }
        o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (!e) {
          o.error = file + ": " + e.error().message;
          return;
        }
        o.ok = true;
        o.iterations = e->iterations;
        o.chi2_initial = e->chi2_initial;
        o.chi2_final = e->chi2_final;
        o.converged = e->converged();
        o.warnings = atnet::graph::solution_warnings(net, e.value());
        if (o.certificate && !o.certificate->certified)
          o.warnings.push_back(certificate_line(*o.certificate));
        if (options.covariances) {
          auto fj = frames_json(net, e.value(), eo.value());
          if (!fj) {
            o.ok = false;
            o.error = file + ": " + fj.error().message;
            return;
          }
          o.frames_json = std::move(fj).value();
        }
        o.reason =
            atnet::graph::word(e->reason) + (e->message.empty() ? "" : ": " + e->message);
        if (options.certify && !o.certificate) {
          auto c = atnet::graph::certify(net, e->poses,
                                         e->reference.empty() ? 0 : e->reference.front(),
                                         options.certificate);
          if (c) {
            o.certificate = certificate_report(c.value());
            if (!c->certified) o.warnings.push_back(certificate_line(*o.certificate));
          } else {
            o.certificate_error = c.error().message;
            o.warnings.push_back("no certificate: " + c.error().message);
          }
        }
        if (!out_dir) return;
        const std::filesystem::path in(file);
        const std::filesystem::path target = std::filesystem::path(*out_dir) / in.filename();
        std::error_code ec;
        if (std::filesystem::equivalent(in, target, ec)) {
          o.ok = false;
          o.input_error = true;
          o.error = target.string() + ": is the input file; refusing to overwrite it";
          return;
        }
        auto text = atnet::io::write_network(with_poses(net, e.value()), l.report.format);
        if (!text) {
          o.ok = false;
          o.error = file + ": cannot write the result: " + text.error().message;
          return;
        }
        for (const auto& [path, content] :
             {std::pair{target.string(), text.value()},
              std::pair{target.string() + ".json", json_of(o) + "\n"}}) {
          if (atnet::Status s = atnet::io::write_file_atomic(path, content, force); !s) {
            o.ok = false;
            o.input_error = true;
            o.error = s.message() + (force ? "" : " (the force option replaces it)");
            return;
          }
        }
      },
      r.value());
  return o;
}

Status prepare_out_dir(const std::string& dir) {
  std::error_code ec;
  if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)) {
    return Error{dir + ": exists and is not a directory"};
  }
  // Another process (a batch's other worker) may create it between the test and here:
  // create_directories then reports false without an error, and the folder is there.
  std::filesystem::create_directories(dir, ec);
  std::error_code ec_dir;
  if (ec || !std::filesystem::is_directory(dir, ec_dir)) {
    return Error{dir + ": cannot create the directory: " + (ec ? ec : ec_dir).message()};
  }
  return {};
}

}  // namespace atnet::tasks
