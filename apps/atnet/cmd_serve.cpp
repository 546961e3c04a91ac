// atnet serve: maps kept solved in a long-running process, answering HTTP (the library's map
// service, atnet/service/map_service.hpp, behind atnet/service/http.hpp). Built into the
// program atnet-serve, which `atnet serve` runs (serve_exec.cpp): the HTTP library comes as a
// shared library built against the shared C++ runtime, and the atnet program links its runtime
// statically for a fast start.
#include <pthread.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <thread>

#include "atnet/service/http.hpp"
#include "atnet/service/map_service.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "serve.hpp"

namespace atnet::cli {
namespace {

const char* kServeHelp =
    "usage: atnet serve FILE... [--host 127.0.0.1] [--port 8080] [--state DIR] [--token-file F]\n"
    "                           [solve options]\n"
    "\n"
    "Keeps each map solved (the batch estimator and its marginals, factored once) and as the\n"
    "recursive estimator, and answers HTTP in the keys of the command line's --json. A map's\n"
    "name is its file's name without the extension. ATs added to a map go through the recursive\n"
    "estimator as a robot's would (an AT between known frames is a sensing, through the\n"
    "paper's χ² gate: a rejected one is reported and changes nothing); the batch solution is\n"
    "re-solved for the first question after an addition. The viewer is at /.\n"
    "\n"
    "endpoints (JSON; errors are 4xx with {\"error\": message}, and change nothing):\n"
    "  GET  /health                         {status maps uptime_seconds}\n"
    "  GET  /version                        {name version}\n"
    "  GET  /maps                           the maps' names\n"
    "  GET  /maps/NAME                      summary: name file dimension frames ats version\n"
    "                                       rejected_additions chi2_recursive journal\n"
    "  GET  /maps/NAME/relative?from=A&to=B[&method=global|reduce|recursive|unscented]\n"
    "       [&degrees=1][&confidence=P]     B relative to A: the object `atnet query FILE A B\n"
    "                                       --json` prints\n"
    "  POST /maps/NAME/relative  [[A,B],…]  (same parameters) the list `query --pairs` prints\n"
    "  GET  /maps/NAME/frames               every frame's {frame pose covariance}\n"
    "  GET  /maps/NAME/reduce?from=A&to=B[&strategy=S][&steps=1]\n"
    "                                       the object `atnet reduce FILE A B --json` prints\n"
    "                                       (with steps=1, as with --verbose)\n"
    "  GET  /maps/NAME/compare?from=A&to=B[&samples=N][&seconds=S][&seed=K]\n"
    "                                       the object `atnet compare FILE A B --json` prints\n"
    "                                       (Monte Carlo: 2000 draws or 3 s by default; at most\n"
    "                                       100000 draws and 60 s)\n"
    "  POST /maps/NAME/ats  {\"name\",\"from\",\"to\",\"mean\",\"covariance\"[,\"gate\"]} or a list\n"
    "                                       of them: each one's step {name from to kind\n"
    "                                       applied [d2 threshold] [detail] frames ats version}.\n"
    "                                       mean: x y θ (radians) or x y z qx qy qz qw;\n"
    "                                       covariance: rows, as --json prints them; \"gate\":\n"
    "                                       false takes an AT between known frames ungated;\n"
    "                                       \"range_bearing\": [r, b] (3-D [r, az, el]) instead\n"
    "                                       of mean: a range-bearing sensing. Consecutive\n"
    "                                       sensings of one relation in a list are gated each,\n"
    "                                       merged, and gated again (Section 6.2)\n"
    "  POST /maps/NAME/solve                re-solve now (curl -d '' URL): {frames ats version iterations\n"
    "                                       chi2_initial chi2_final converged ... seconds}\n"
    "  GET  /maps/NAME/view                 what the viewer draws\n"
    "  GET  /                               the viewer\n"
    "\n"
    "examples:\n"
    "  atnet serve data/manhattan400.g2o --port 8080 --state /var/lib/atnet &\n"
    "  curl 'http://127.0.0.1:8080/maps/manhattan400/relative?from=0&to=399'\n"
    "  curl -d '[[\"0\",\"10\"],[\"5\",\"300\"]]' http://127.0.0.1:8080/maps/manhattan400/relative\n"
    "  curl -d '{\"from\":\"399\",\"to\":\"400\",\"mean\":[1,0,0],\n"
    "            \"covariance\":[[0.01,0,0],[0,0.01,0],[0,0,0.001]]}' \\\n"
    "       http://127.0.0.1:8080/maps/manhattan400/ats\n"
    "\n"
    "options:\n"
    "  --host H              the address to listen on (default 127.0.0.1: this machine only)\n"
    "  --port P              the port (default 8080; 0: any free port, said on stderr)\n"
    "  --state DIR           keep a journal of each map's accepted ATs in DIR (NAME.journal),\n"
    "                        each on disk before its reply; a restart replays them. A journal\n"
    "                        written over another version of the file is refused\n"
    "  --token T             POST requests need the header 'Authorization: Bearer T'\n"
    "  --token-file F        the same, the token read from the file's first line (a token on\n"
    "                        the command line is visible to the machine's other users)\n"
    "  --threads N           requests answered at once (default 16)\n"
    "  --max-body BYTES      the largest request body taken (default 1048576)\n"
    "  --skip-bad            skip bad ATs of the files (each reported) instead of failing\n"
    "  solve options         as for 'atnet solve' (--init, --robust, --outliers, --calibrate,\n"
    "                        --gate, --relinearise-threshold, ...): how each map is prepared and\n"
    "                        solved, and the gate of its additions\n"
    "\n"
    "Stops on SIGINT or SIGTERM (what was acknowledged is already in the journal).\n";

}  // namespace

int serve_main(const std::vector<std::string>& argv) {
  Args a(argv, with_solve_flags({"help", "skip-bad", "calibrate"}),
         with_outlier_options(with_solve_options({"host", "port", "state", "token", "token-file", "threads", "max-body"})));
  if (a.flag("help")) return std::fputs(kServeHelp, stdout), kExitOk;
  SolveRequest so;
  std::string err;
  if (!a.ok() || !read_solve_options(a, so, err)) return usage_error(a.ok() ? err : a.error(), kServeHelp);
  if (a.positional().empty()) return usage_error("serve needs at least one FILE", kServeHelp);
  atnet::service::ServiceOptions opt;
  opt.solve = so;
  opt.skip_bad = a.flag("skip-bad");
  if (auto s = a.option("state")) opt.state_dir = *s;
  opt.token = a.option("token").value_or("");
  if (auto f = a.option("token-file")) {
    if (a.option("token")) return usage_error("--token and --token-file: one of them", kServeHelp);
    std::ifstream in(*f);
    if (!in || !std::getline(in, opt.token) || opt.token.empty())
      return usage_error(*f + ": cannot read a token from its first line", kServeHelp);
    if (!opt.token.empty() && opt.token.back() == '\r') opt.token.pop_back();
  }
  atnet::service::HttpOptions http;
  http.host = a.option("host").value_or("127.0.0.1");
  auto integer = [&](const char* name, long lo, long hi, long fallback, long& out) {
    const auto t = a.option(name);
    if (!t) return out = fallback, true;
    char* end = nullptr;
    const long v = std::strtol(t->c_str(), &end, 10);
    if (t->empty() || *end || v < lo || v > hi) {
      err = std::string("--") + name + " must be an integer from " + std::to_string(lo) + " to " +
            std::to_string(hi) + ", not '" + *t + "'";
      return false;
    }
    return out = v, true;
  };
  long port = 0, threads = 0, max_body = 0;
  if (!integer("port", 0, 65535, 8080, port) || !integer("threads", 1, 1024, 16, threads) ||
      !integer("max-body", 1, 1L << 34, 1L << 20, max_body))
    return usage_error(err, kServeHelp);
  http.port = static_cast<int>(port);
  http.threads = static_cast<int>(threads);
  opt.max_body = static_cast<std::size_t>(max_body);

  // SIGINT and SIGTERM are taken by one thread (sigwait), started first: every other thread,
  // the server's included, starts with them blocked. Before the server listens nothing has been
  // acknowledged, so a stop then ends the process at once; after, the server is stopped (and
  // asked again until it is: a server not yet listening ignores a stop).
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  std::atomic<atnet::service::HttpServer*> live{nullptr};
  std::atomic<bool> finished{false};
  std::thread stopper([&] {
    int sig = 0;
    sigwait(&stop_signals, &sig);
    if (finished) return;
    atnet::service::HttpServer* s = live.load();
    if (!s) {
      say("stopped before serving (nothing was acknowledged)");
      std::_Exit(128 + sig);
    }
    while (!finished) {
      s->stop();
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  auto end_stopper = [&] {
    finished = true;
    pthread_kill(stopper.native_handle(), SIGTERM);  // (wakes it if it still waits)
    stopper.join();
  };

  bool usage = false;
  auto service = atnet::service::MapService::open(a.positional(), opt, [](const std::string& n) { say(n); }, &usage);
  if (!service) return end_stopper(), say(service.error().message), usage ? kExitUsage : kExitFailed;
  auto server = atnet::service::HttpServer::bind(**service, http);
  if (!server) return end_stopper(), say(server.error().message), kExitFailed;
  say("serving " + std::to_string((*service)->names().size()) + " map(s) at http://" + http.host +
      ":" + std::to_string((*server)->bound_port()) + "/");
  live = server->get();
  const atnet::Status ran = (*server)->run();
  end_stopper();
  if (!ran) return say(ran.message()), kExitFailed;
  say("stopped");
  return kExitOk;
}

}  // namespace atnet::cli
