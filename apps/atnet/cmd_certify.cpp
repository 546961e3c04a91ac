// atnet certify: is each file's answer the global optimum?
#include <cstdio>
#include <string>
#include <vector>

#include "commands.hpp"
#include "common.hpp"
#include "atnet/tasks/solve_file.hpp"

namespace atnet::cli {
namespace {

const char* kCertifyHelp =
    "usage: atnet certify FILE... [options]\n"
    "\n"
    "Solves each logged network as 'atnet solve' does (with the same options: --init file\n"
    "certifies what the file's start reaches) and certifies the answer: is it the global\n"
    "optimum, or a local minimum? The certificate is SE-Sync's (Rosen et al., IJRR 2019) and is\n"
    "exact for the isotropic problem, in which each AT's information is reduced to one weight on\n"
    "its rotation and one on its translation as SE-Sync's g2o reader reduces them (2-D:\n"
    "tau = 2 / tr(I_t^-1), kappa = I_theta; 3-D: tau = 3 / tr(I_t^-1), kappa = 3 / (2 tr(I_R^-1))).\n"
    "The answer is refined to the isotropic problem's nearest critical point, and certified when\n"
    "S = Q - Lambda there is positive semidefinite to the tolerance (a block Cholesky of the\n"
    "shifted certificate matrix proves it); otherwise lambda_min(S) < 0 and the bound say how far\n"
    "above the optimum it may be. One line per file; exit 0 when every answer is certified, 1\n"
    "when one is not (or a solve failed), 2 for bad input.\n"
    "\n"
    "options:\n"
    "  --tolerance T         certified when lambda_min(S) >= -T x the largest rotational\n"
    "                        diagonal entry of the isotropic problem (default 1e-10)\n"
    "  --isotropic           read each AT's information as its kappa and tau (a matrix that is\n"
    "                        not positive definite is read where its blocks are, as\n"
    "                        cubicle.g2o's) and certify the isotropic problem's optimum reached\n"
    "                        through the staircase from the solve's answer\n"
    "  --json                one JSON object per file (an array for several): file frames ats\n"
    "                        chi2_final converged solve_seconds certified lambda_min tolerance\n"
    "                        suboptimality_bound seconds isotropic_cost estimate_isotropic_cost\n"
    "                        rotation_change refine_iterations refine_converged problem warnings\n"
    "  --skip-bad            skip bad ATs (each reported) instead of failing\n"
    "  --calibrate           calibrate the noise models first (atnet calibrate; --groups SPEC)\n"
    "  and the estimator's options of 'atnet solve' (--init --algorithm --robust --outliers\n"
    "  --threads --reference ...)\n";

std::string json_of_certified(const atnet::tasks::Outcome& o) {
  atnet::io::Json j;
  j.begin_object().key("file").value(o.file);
  if (!o.ok || !o.certificate) {
    j.key("error").value(o.ok ? o.certificate_error : o.error).end_object();
    return j.str();
  }
  j.key("frames").value(o.frames).key("ats").value(o.ats).key("chi2_final").value(o.chi2_final);
  j.key("converged").value(o.converged).key("solve_seconds").value(o.seconds);
  atnet::tasks::json_certificate_keys(j, *o.certificate);
  if (o.outliers) atnet::tasks::json_outliers(j, *o.outliers);
  json_warnings(j, o.warnings);
  j.end_object();
  return j.str();
}

}  // namespace

int run_certify(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "json", "skip-bad", "calibrate", "isotropic"}),
         with_outlier_options(with_solve_options({"tolerance"})));
  if (a.flag("help")) return std::fputs(kCertifyHelp, stdout), kExitOk;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_solve_options(a, so, err))
    return usage_error(a.ok() ? err : a.error(), kCertifyHelp);
  atnet::tasks::SolveFileOptions fo;
  fo.solve = so;
  fo.skip_bad = a.flag("skip-bad");
  fo.certify = true;
  fo.isotropic = a.flag("isotropic");
  fo.certificate.threads = so.estimate.threads;
  if (auto t = a.number("tolerance")) {
    if (!(*t > 0.0 && *t < 1.0)) return usage_error("--tolerance must be in (0, 1)", kCertifyHelp);
    fo.certificate.tolerance = *t;
  }
  if (!a.ok()) return usage_error(a.error(), kCertifyHelp);
  const auto& files = a.positional();
  if (files.empty()) return usage_error("certify needs at least one FILE", kCertifyHelp);
  int code = kExitOk;
  std::vector<std::string> json;
  for (const auto& file : files) {
    const atnet::tasks::Outcome o = atnet::tasks::solve_file(file, fo);
    for (const auto& line : o.notes) say(line);
    if (o.outliers)
      for (const auto& line : outlier_lines(o.file, *o.outliers)) say(line);
    if (!o.ok) {
      say(o.error);
      code = std::max(code, o.input_error ? kExitUsage : kExitFailed);
    } else if (!o.certificate) {
      say(o.file + ": no certificate: " + o.certificate_error);
      code = std::max(code, kExitFailed);
    } else {
      for (const auto& w : o.warnings)
        if (w != atnet::tasks::certificate_line(*o.certificate)) say("warning: " + o.file + ": " + w);
      if (!o.certificate->certified || !o.converged) code = std::max(code, kExitFailed);
    }
    if (a.flag("json")) {
      json.push_back(json_of_certified(o));
    } else if (o.ok && o.certificate) {
      std::printf("%s: %s; chi2 %.6g, %s, solve %.3f s, certificate %.3f s\n", o.file.c_str(),
                  atnet::tasks::certificate_line(*o.certificate).c_str(), o.chi2_final,
                  o.reason.c_str(), o.seconds, o.certificate->seconds);
    }
  }
  if (a.flag("json")) print_json_per_file(json);
  return code;
}

}  // namespace atnet::cli
