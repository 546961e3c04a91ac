// Drives the real atnet binary: exit codes, messages, JSON validity and values against the library.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>

#include "atnet/gaussian.hpp"
#include "atnet/graph/marginals.hpp"
#include "atnet/graph/network_monte_carlo.hpp"
#include "atnet/monte_carlo.hpp"
#include "atnet/graph/recursive.hpp"
#include "atnet/graph/reduce.hpp"
#include "atnet/graph/simulate.hpp"
#include "atnet/graph/trust.hpp"
#include "atnet/io/network_io.hpp"
#include "support/json.hpp"
#include "support/shared_data.hpp"

namespace {

namespace fs = std::filesystem;
using atnet::test::JsonValue;

struct Outcome {
  int code = -1;
  std::string out, err;
};

Outcome atnet(const std::string& args) {
  const fs::path dir = fs::temp_directory_path() / ("atnet_cli_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string err_file = (dir / "stderr").string();
  const std::string cmd = std::string(ATNET_BINARY) + " " + args + " 2>" + err_file;
  Outcome r;
  FILE* p = ::popen(cmd.c_str(), "r");
  std::array<char, 4096> buf{};
  for (std::size_t n; (n = std::fread(buf.data(), 1, buf.size(), p)) > 0;)
    r.out.append(buf.data(), n);
  const int status = ::pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_file);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

JsonValue json(const Outcome& r) {
  JsonValue v;
  std::string error;
  EXPECT_TRUE(atnet::test::parse_json(r.out, v, error)) << error << "\n" << r.out;
  return v;
}

const std::string kData = ATNET_DATA_DIR;

struct TempDir {
  fs::path path =
      fs::temp_directory_path() / ("atnet_cli_out_" + std::to_string(::getpid()) + "_" +
                                   std::to_string(reinterpret_cast<std::uintptr_t>(this)));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

TEST(Cli, HelpAndUsage) {
  EXPECT_EQ(atnet("--help").code, 0);
  EXPECT_EQ(atnet("").code, 2);
  const Outcome u = atnet("frobnicate");
  EXPECT_EQ(u.code, 2);
  EXPECT_NE(u.err.find("unknown command 'frobnicate'"), std::string::npos);
  for (const char* c : {"solve", "query", "reduce", "compare", "mc", "plot", "simulate", "info",
                        "chain", "plan", "replay"}) {
    SCOPED_TRACE(c);
    const Outcome h = atnet(std::string(c) + " --help");
    EXPECT_EQ(h.code, 0);
    EXPECT_NE(h.out.find("usage: atnet " + std::string(c)), std::string::npos);
    EXPECT_EQ(atnet(std::string(c) + " --no-such-option").code, 2);
  }
  EXPECT_EQ(atnet("query " + kData + "/fig3.atn t").code, 2);
  EXPECT_EQ(atnet("query " + kData + "/fig3.atn t v --confidence 1.5").code, 2);
  EXPECT_EQ(atnet("solve " + kData + "/fig3.atn --backend magic").code, 2);
}

TEST(Cli, BadInputNamesTheFileAndLine) {
  TempDir t;
  const std::string bad = (t.path / "bad.g2o").string();
  std::ofstream(bad)
      << "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 nan 1\n";
  const Outcome r = atnet("solve " + bad);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(bad + ":3:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("not a finite number"), std::string::npos) << r.err;
  const Outcome m = atnet("query " + (t.path / "missing.g2o").string() + " 0 1");
  EXPECT_EQ(m.code, 2);
  EXPECT_NE(m.err.find("missing.g2o"), std::string::npos);
  const Outcome f = atnet("query " + kData + "/fig3.atn t nowhere");
  EXPECT_EQ(f.code, 2);
  EXPECT_NE(f.err.find("no frame named 'nowhere'"), std::string::npos);
}

// The library's global estimate of b relative to a in a 2-D file.
atnet::AT2 library_relative(const std::string& file, const char* a, const char* b) {
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  auto e = atnet::graph::estimate(net);
  auto m = atnet::graph::Marginals<atnet::Pose2>::compute(net, e.value());
  return m->relative(*net.find_frame(a), *net.find_frame(b)).value();
}

// A query's JSON mean (absolute tolerance) and covariance (relative) against an AT.
void expect_json_at(const JsonValue& j, const atnet::AT2& rel, double mean_tol, double cov_tol) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(j["mean"][i].number, rel.mean.vector()(i), mean_tol);
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(j["covariance"][i][k].number, rel.cov(i, k), cov_tol * rel.cov.norm());
  }
}

TEST(Cli, QueryJsonMatchesTheLibrary) {
  const Outcome r = atnet("query " + kData + "/fig3.atn t v --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  EXPECT_EQ(j["from"].string, "t");
  EXPECT_EQ(j["method"].string, "global");
  // The command line starts a file without initial estimates from the chordal relaxation, the
  // library from the tree: both converge to the optimum within the estimator's tolerance.
  const auto rel = library_relative(kData + "/fig3.atn", "t", "v");
  expect_json_at(j, rel, 1e-8, 1e-10);
  const auto el = atnet::error_ellipse({rel.mean.x, rel.mean.y}, rel.cov.topLeftCorner<2, 2>(), 0.9);
  EXPECT_NEAR(j["ellipse"]["half_major"].number, el.half_major, 1e-8);
  EXPECT_NEAR(j["ellipse"]["confidence"].number, 0.9, 0);
}

// The recursive estimator (ATs in file order, then a final re-linearisation) answers a query
// with the batch optimum's AT; it is checked against the library's global estimate.
TEST(Cli, QueryRecursiveMatchesTheGlobalEstimate) {
  const std::string file = kData + "/manhattan400.g2o";
  const Outcome r = atnet("query " + file + " 0 399 --method recursive --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  EXPECT_EQ(j["method"].string, "recursive");
  expect_json_at(j, library_relative(file, "0", "399"), 1e-6, 1e-6);
  const Outcome bad = atnet("query " + file + " 0 399 --method kalman");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("global, reduce, recursive or unscented"), std::string::npos);
  EXPECT_EQ(atnet("query " + file + " 0 399 --method recursive --relinearise-interval 0").code, 2);
}

// The recursive estimator's final re-linearisation cut short by --max-iterations is not an
// optimum, and replay, query and compare say so; the batch solve's χ² (the optimum, solved
// independently) shows it was not one, and the default run reaches it without the warning.
TEST(Cli, ARecursiveAnswerCutShortByItsIterationLimitSaysSo) {
  const std::string file = kData + "/manhattan400.g2o";
  const Outcome solved = atnet("solve " + file + " --json");
  ASSERT_EQ(solved.code, 0) << solved.err;
  const double optimum = json(solved)["chi2_final"].number;
  auto warned = [](const JsonValue& j) {
    for (const auto& w : j["warnings"].array)
      if (w.string.find("iteration limit") != std::string::npos) return true;
    return false;
  };
  const Outcome cut = atnet("replay " + file + " --max-iterations 1 --json");
  ASSERT_EQ(cut.code, 0) << cut.err;
  const JsonValue jc = json(cut);
  EXPECT_GT(jc["chi2_final"].number, optimum * (1 + 1e-6));
  EXPECT_TRUE(warned(jc));
  EXPECT_NE(cut.err.find("iteration limit"), std::string::npos) << cut.err;
  const Outcome full = atnet("replay " + file + " --json");
  ASSERT_EQ(full.code, 0) << full.err;
  const JsonValue jf = json(full);
  EXPECT_NEAR(jf["chi2_final"].number, optimum, 1e-6 * optimum);
  EXPECT_FALSE(warned(jf));
  const Outcome q = atnet("query " + file + " 0 399 --method recursive --max-iterations 1 --json");
  ASSERT_EQ(q.code, 0) << q.err;
  EXPECT_TRUE(warned(json(q)));
  const Outcome c = atnet("compare " + file + " 0 399 --samples 0 --max-iterations 1 --json");
  ASSERT_EQ(c.code, 0) << c.err;
  bool recursive_warned = false;
  const JsonValue jcmp = json(c);
  for (const auto& w : jcmp["warnings"].array)
    recursive_warned |= w.string.rfind("recursive: the estimator stopped at its iteration limit", 0) == 0;
  EXPECT_TRUE(recursive_warned) << c.err;
}

TEST(Cli, PlanJsonMatchesTheLibraryAndDrawsASvg) {
  TempDir t;
  const std::string file = kData + "/manhattan400.g2o";
  const std::string svg = (t.path / "plan.svg").string();
  const Outcome r = atnet("plan " + file + " 399 0 --sigma 0.1,0.1,0.02 --from 0 --to 399 " +
                          "--region -16,-26,-12,-26,-12,-20,-16,-20 --json --svg " + svg);
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  auto map = atnet::graph::replay(net);
  ASSERT_TRUE(map.ok() && map->relinearise().ok());
  auto id = [&](const char* n) { return *map->network().find_frame(n); };
  const auto plan = map->plan(id("399"), id("0"),
                              Eigen::Matrix3d(Eigen::Vector3d(0.01, 0.01, 0.0004).asDiagonal()),
                              id("0"), id("399"))
                        .value();
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(j["before"]["covariance"][i][k].number, plan.before.cov(i, k),
                  1e-9 * plan.before.cov.norm());
      EXPECT_NEAR(j["after"]["covariance"][i][k].number, plan.after.cov(i, k),
                  1e-9 * plan.after.cov.norm());
    }
  EXPECT_GT(j["region"]["probability_after"].number, j["region"]["probability_before"].number);
  std::ifstream in(svg);
  const std::string pic((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(pic.find("</svg>"), std::string::npos);
  // Bad usage: no --sigma, a wrong count, a negative one, a non-convex region, unknown frame.
  EXPECT_EQ(atnet("plan " + file + " 399 0").code, 2);
  EXPECT_EQ(atnet("plan " + file + " 399 0 --sigma 0.1,0.1").code, 2);
  EXPECT_EQ(atnet("plan " + file + " 399 0 --sigma 0.1,-0.1,0.1").code, 2);
  EXPECT_EQ(atnet("plan " + file + " 399 0 --sigma 0.1,0.1,0.1 --region 0,0,1,1,1,0,0,1").code, 2);
  EXPECT_EQ(atnet("plan " + file + " 399 nowhere --sigma 0.1,0.1,0.1").code, 2);
  // The existing picture is not replaced unless asked.
  EXPECT_EQ(atnet("plan " + file + " 399 0 --sigma 0.1,0.1,0.02 --svg " + svg).code, 2);
}

TEST(Cli, ReduceJsonGivesThePapersExpression) {
  const Outcome r = atnet("reduce " + kData + "/fig3.atn t v --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  EXPECT_EQ(j["expression"].string, "(A^R \u2295 B) \u2297 C \u2297 (D \u2295 E)");
  EXPECT_EQ(j["kind"].string, "series-parallel");
  const JsonValue d = json(atnet("reduce " + kData + "/fig3.atn w u --json"));
  EXPECT_EQ(d["kind"].string, "delta-y");
}

TEST(Cli, SolveWritesAtomicallyAndNeverOverwritesUnasked) {
  TempDir t;
  const std::string log = (t.path / "sim.g2o").string();
  ASSERT_EQ(atnet("simulate --poses 300 --seed 4 --out " + log).code, 0);
  ASSERT_TRUE(fs::exists(t.path / "sim.truth.g2o"));
  EXPECT_EQ(atnet("simulate --poses 300 --out " + log).code, 2);  // exists
  fs::create_directories(t.path / "out");
  const Outcome s = atnet("solve " + log + " --out " + (t.path / "out").string() + " --json");
  ASSERT_EQ(s.code, 0) << s.err;
  const JsonValue j = json(s);
  EXPECT_EQ(j["frames"].number, 300);
  EXPECT_TRUE(j["converged"].boolean);
  EXPECT_LT(j["chi2_final"].number, j["chi2_initial"].number);
  ASSERT_TRUE(fs::exists(t.path / "out" / "sim.g2o"));
  ASSERT_TRUE(fs::exists(t.path / "out" / "sim.g2o.json"));
  // The written network re-reads, and solving it again changes nothing.
  const JsonValue again = json(atnet("solve " + (t.path / "out" / "sim.g2o").string() + " --json"));
  EXPECT_NEAR(again["chi2_initial"].number, j["chi2_final"].number, 1e-6 * j["chi2_final"].number);
  // A second run keeps the existing output; --force replaces it.
  EXPECT_EQ(atnet("solve " + log + " --out " + (t.path / "out").string()).code, 2);
  EXPECT_EQ(atnet("solve " + log + " --out " + (t.path / "out").string() + " --force").code, 0);
  // The input itself is never the output.
  EXPECT_EQ(atnet("solve " + log + " --out " + t.path.string() + " --force").code, 2);
  // A missing output folder is created (with its parents); a file in its place is an error.
  const Outcome made = atnet("solve " + log + " --out " + (t.path / "new" / "deeper").string());
  EXPECT_EQ(made.code, 0) << made.err;
  EXPECT_TRUE(fs::exists(t.path / "new" / "deeper" / "sim.g2o"));
  std::ofstream(t.path / "plain") << "x";
  const Outcome file = atnet("solve " + log + " --out " + (t.path / "plain").string());
  EXPECT_EQ(file.code, 2);
  EXPECT_NE(file.err.find("exists and is not a directory"), std::string::npos) << file.err;
  for (const auto& p : fs::directory_iterator(t.path / "out"))
    EXPECT_EQ(p.path().string().find(".tmp."), std::string::npos) << p.path();
}

TEST(Cli, SeveralFilesInParallel) {
  const Outcome r = atnet("solve " + kData + "/fig1.atn " + kData + "/fig2.atn " + kData +
                          "/fig3.atn --jobs 2 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  ASSERT_EQ(j.array.size(), 3u);
  EXPECT_NE(j[2]["file"].string.find("fig3.atn"), std::string::npos);
}

TEST(Cli, MonteCarloIsReproducibleAndDrawsASvg) {
  TempDir t;
  const std::string svg = (t.path / "mc.svg").string();
  const Outcome a =
      atnet("mc " + kData + "/fig1.atn W R4 --samples 500 --seed 7 --json --svg " + svg);
  const Outcome b = atnet("mc " + kData + "/fig1.atn W R4 --samples 500 --seed 7 --json");
  ASSERT_EQ(a.code, 0) << a.err;
  EXPECT_EQ(a.out, b.out);
  const JsonValue j = json(a);
  EXPECT_EQ(j["samples"].number, 500);
  std::ifstream in(svg);
  const std::string pic((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(pic.find("<svg"), std::string::npos);
  EXPECT_NE(pic.find("<ellipse"), std::string::npos);
  EXPECT_EQ(atnet("mc " + kData + "/fig1.atn W R4 --samples 100 --svg " + svg).code, 2);  // exists
}

// reduce's options and outputs against the library's reduction.
TEST(Cli, ReduceStrategiesMinimiseAndJsonMatchTheLibrary) {
  const std::string file = kData + "/fig3.atn";
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  const auto w = *net.find_frame("w"), u = *net.find_frame("u");
  for (const std::string st : {"auto", "delta-y", "delete"}) {
    SCOPED_TRACE(st);
    const Outcome r = atnet("reduce " + file + " w u --json --strategy " + st);
    ASSERT_EQ(r.code, 0) << r.err;
    const JsonValue j = json(r);
    atnet::graph::ReduceOptions o;
    o.strategy = st == "delete"    ? atnet::graph::ReduceStrategy::kDelete
                 : st == "delta-y" ? atnet::graph::ReduceStrategy::kDeltaY
                                   : atnet::graph::ReduceStrategy::kAuto;
    const auto lib = atnet::graph::reduce(net, w, u, o).value();
    expect_json_at(j, lib.at, 1e-12, 1e-12);
    EXPECT_EQ(j["expression"].string, lib.expression);
    EXPECT_EQ(j["strategy"].string, st);
    EXPECT_EQ(j["steps"]["series"].number, lib.series_steps);
    EXPECT_EQ(j["steps"]["parallel"].number, lib.parallel_steps);
    EXPECT_EQ(j["steps"]["delta_y"].number, lib.delta_y_steps);
    EXPECT_EQ(j["deleted"].array.size(), lib.deleted.size());
  }
  {  // Delta-Y with consistent means: the library's answer, and said in JSON
    const Outcome r = atnet("reduce " + file + " w u --json --delta-y-means consistent");
    ASSERT_EQ(r.code, 0) << r.err;
    atnet::graph::ReduceOptions o;
    o.consistent_delta_y = true;
    const auto lib = atnet::graph::reduce(net, w, u, o).value();
    const auto merged = atnet::graph::reduce(net, w, u).value();
    ASSERT_GT(atnet::minus(lib.at.mean, merged.at.mean).norm(), 1e-9);  // they differ
    expect_json_at(json(r), lib.at, 1e-12, 1e-12);
    EXPECT_EQ(json(r)["delta_y_means"].string, "consistent");
    EXPECT_EQ(json(atnet("reduce " + file + " w u --json"))["delta_y_means"].string, "merged");
    // compare shows the other means as a row of its own where Delta-Y was used
    const Outcome c = atnet("compare " + file + " w u --samples 0");
    ASSERT_EQ(c.code, 0) << c.err;
    EXPECT_NE(c.out.find("reduce (auto, consistent Delta-Y)"), std::string::npos) << c.out;
    const Outcome c2 = atnet("compare " + file + " w u --samples 0 --delta-y-means consistent");
    EXPECT_NE(c2.out.find("reduce (auto, merged Delta-Y)"), std::string::npos) << c2.out;
  }
  const Outcome text = atnet("reduce " + file + " w u --strategy delete");
  EXPECT_NE(text.out.find("steps: 2 series, 1 parallel, 0 Delta-Y and 1 deletion steps; deleted: C"),
            std::string::npos)
      << text.out;
  const Outcome verbose = atnet("reduce " + file + " w u --verbose");
  EXPECT_NE(verbose.out.find("Delta-Y Y1: the triangle of A = A, B = B, C = C"), std::string::npos)
      << verbose.out;
  // Bad usage: exit 2, nothing printed.
  for (const std::string bad :
       {"--strategy magic", "--minimise z", "--minimise x,,y", "--delta-y-means averaged"}) {
    SCOPED_TRACE(bad);
    const Outcome r = atnet("reduce " + file + " w u " + bad);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_EQ(r.out, "");
  }
  EXPECT_NE(atnet("reduce " + file + " w u --minimise z").err.find("unknown component 'z'"),
            std::string::npos);
  // Frames that no chain of ATs relates: a failed computation, exit 1.
  TempDir t;
  const std::string two = (t.path / "two.atn").string();
  std::ofstream(two) << "at A a b 1 0 0 sigma 0.1 0.1 0.01\nat B c d 1 0 0 sigma 0.1 0.1 0.01\n";
  const Outcome apart = atnet("reduce " + two + " a d");
  EXPECT_EQ(apart.code, 1);
  EXPECT_NE(apart.err.find("different components"), std::string::npos) << apart.err;
}

// compare on a real log: every row answers (the reducer deletes, Delta-Y alone does not apply),
// the recursive estimator's online answer differs from its finished one, and the Monte Carlo
// row says how many draws it made.
// Many pairs from one solve: arguments and a --pairs file (or stdin) in input order, each equal
// to the library's marginals; a pairs file naming an unknown frame names its line.
TEST(Cli, QueryManyPairsFromOneSolve) {
  TempDir t;
  const std::string file = kData + "/manhattan400.g2o";
  const std::string pairs = (t.path / "pairs.txt").string();
  std::ofstream(pairs) << "# from to\n10 20\n\n399 0   # backwards\n";
  const Outcome r = atnet("query " + file + " 0 399 5 6 --pairs " + pairs + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  ASSERT_EQ(j.array.size(), 4u);
  const std::pair<const char*, const char*> want[] = {{"0", "399"}, {"5", "6"}, {"10", "20"}, {"399", "0"}};
  for (std::size_t k = 0; k < 4; ++k) {
    SCOPED_TRACE(k);
    EXPECT_EQ(j[k]["from"].string, want[k].first);
    EXPECT_EQ(j[k]["to"].string, want[k].second);
    expect_json_at(j[k], library_relative(file, want[k].first, want[k].second), 1e-6, 1e-6);
    EXPECT_TRUE(j[k].has("warnings"));
  }
  // stdin, and the recursive method keeping one map for every pair.
  const Outcome in = atnet("query " + file + " --method recursive --json --pairs - < " + pairs);
  ASSERT_EQ(in.code, 0) << in.err;
  const JsonValue ji = json(in);
  ASSERT_EQ(ji.array.size(), 2u);
  expect_json_at(ji[1], library_relative(file, "399", "0"), 1e-6, 1e-6);
  std::ofstream(pairs) << "10 20\n10 nowhere\n";
  const Outcome bad = atnet("query " + file + " --pairs " + pairs);
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find(pairs + ":2: " + file + " has no frame named 'nowhere'"), std::string::npos)
      << bad.err;
  EXPECT_EQ(bad.out, "");
  std::ofstream(pairs) << "10 20 30\n";
  EXPECT_NE(atnet("query " + file + " --pairs " + pairs).err.find(pairs + ":1: expected 'FROM TO'"),
            std::string::npos);
  EXPECT_EQ(atnet("query " + file + " 0").code, 2);  // an odd pair
}

// solve --covariances: every frame's pose and marginal covariance in the report, against the
// library's marginals taken another way (the joint marginal of the reference and the frame).
TEST(Cli, SolveCovariancesWritesEveryFramesMarginal) {
  TempDir t;
  const std::string file = kData + "/manhattan400.g2o";
  const Outcome r = atnet("solve " + file + " --covariances --out " + (t.path / "o").string());
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream in(t.path / "o" / "manhattan400.g2o.json");
  const std::string report((std::istreambuf_iterator<char>(in)), {});
  JsonValue j;
  std::string error;
  ASSERT_TRUE(atnet::test::parse_json(report, j, error)) << error;
  ASSERT_EQ(j["marginals"].array.size(), 400u);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  auto e = atnet::graph::estimate(net);
  auto m = atnet::graph::Marginals<atnet::Pose2>::compute(net, e.value());
  for (int f : {0, 1, 137, 399}) {
    SCOPED_TRACE(f);
    const auto& row = j["marginals"][f];
    EXPECT_EQ(row["frame"].string, std::to_string(f));
    const auto rel = m->relative(0, f).value();  // frame 0 is fixed at the origin
    JsonValue as_at;
    as_at.kind = JsonValue::Kind::kObject;
    as_at.object["mean"] = row["pose"];
    as_at.object["covariance"] = row["covariance"];
    expect_json_at(as_at, rel, 1e-8, 1e-9);
  }
  EXPECT_EQ(atnet("solve " + file + " --covariances").code, 2);  // nowhere to put them
}

// Sensing records through the command line: replay's steps and its rejected list, query's
// recursive method reporting the rejected sensing, the global method taking 'sense' as an AT.
TEST(Cli, ReplayAndQueryGateTheFilesSensings) {
  TempDir t;
  const std::string file = (t.path / "s.atn").string();
  const std::string text =
      "at A w r1 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at B r1 r2 1 0 0.1 sigma 0.05 0.05 0.02\n"
      "at L w lm 3 1 0 sigma 0.1 0.1 0.05\n"
      "sense S1 r2 lm 1.07 0.4 -0.2 sigma 0.05 0.05 0.02\n"
      "sense WRONG r2 r1 2.5 -3 1 sigma 0.05 0.05 0.02\n";
  std::ofstream(file) << text;
  const Outcome r = atnet("replay " + file + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  std::vector<std::string> kinds;
  for (const auto& s : j["steps"].array) kinds.push_back(s["kind"].string);
  EXPECT_EQ(kinds, (std::vector<std::string>{"motion", "motion", "motion", "sensing", "sensing"}));
  EXPECT_TRUE(j["steps"][3]["applied"].boolean);
  EXPECT_FALSE(j["steps"][4]["applied"].boolean);
  ASSERT_EQ(j["rejected"].array.size(), 1u);
  EXPECT_EQ(j["rejected"][0]["name"].string, "WRONG");
  EXPECT_EQ(j["rejected"][0]["line"].number, 5);
  EXPECT_NEAR(j["rejected"][0]["threshold"].number, atnet::chi2_quantile(0.99, 3), 1e-9);
  EXPECT_GT(j["rejected"][0]["d2"].number, j["rejected"][0]["threshold"].number);
  EXPECT_EQ(j["sensings_applied"].number, 1);
  const Outcome text_out = atnet("replay " + file);
  EXPECT_NE(text_out.out.find("line 5: sensing WRONG: REJECTED"), std::string::npos) << text_out.out;
  EXPECT_NE(text_out.err.find("sensing 'WRONG' (line 5) rejected"), std::string::npos);
  const Outcome q = atnet("query " + file + " w lm --method recursive --json");
  ASSERT_EQ(q.code, 0) << q.err;
  EXPECT_EQ(json(q)["rejected"][0]["name"].string, "WRONG");
  EXPECT_EQ(atnet("replay " + file + " --gate 1.5").code, 2);
  EXPECT_EQ(atnet("query " + file + " w lm --method recursive --gate 0").code, 2);
  // The global method: a sensing is an ordinary AT.
  std::string as_ats = text;
  for (std::size_t p; (p = as_ats.find("sense ")) != std::string::npos;) as_ats.replace(p, 6, "at ");
  const std::string file2 = (t.path / "a.atn").string();
  std::ofstream(file2) << as_ats;
  const JsonValue g1 = json(atnet("query " + file + " w lm --json"));
  const JsonValue g2 = json(atnet("query " + file2 + " w lm --json"));
  for (int i = 0; i < 3; ++i) EXPECT_EQ(g1["mean"][i].number, g2["mean"][i].number);
}

// --degrees applies to every angle a command takes: plan's angular σ and the warning limit.
TEST(Cli, DegreesApplyToTheAnglesACommandTakes) {
  const std::string file = kData + "/manhattan400.g2o";
  const JsonValue deg =
      json(atnet("plan " + file + " 399 0 --sigma 0.1,0.1,1 --degrees --json"));
  char one_degree[32];
  std::snprintf(one_degree, sizeof one_degree, "%.17g", M_PI / 180);
  const JsonValue rad =
      json(atnet("plan " + file + " 399 0 --sigma 0.1,0.1," + one_degree + " --json"));
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(deg["after"]["covariance"][i][k].number, rad["after"]["covariance"][i][k].number,
                  1e-9 * std::abs(rad["after"]["covariance"][i][i].number));
  // Text output labels the quaternion's order.
  TempDir t;
  const std::string three = (t.path / "q.g2o").string();
  std::ofstream(three) << "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
  EXPECT_NE(atnet("query " + three + " 0 1").out.find("q (x y z w) ("), std::string::npos);
}

// The warnings reach the user: an angular σ past the limit (parking-garage's 148°-σ answer is the
// issue's case; here a chain with 25° per step), and a local minimum's χ².
TEST(Cli, WarningsForAnglesPastTheLimitAndImplausibleChi2) {
  TempDir t;
  const std::string chain = (t.path / "chain.atn").string();
  std::ofstream(chain) << "angles degrees\nat A a b 1 0 0 sigma 0.05 0.05 25\n"
                          "at B b c 1 0 0 sigma 0.05 0.05 25\n";
  for (const std::string cmd : {"chain " + chain + " a b c", "query " + chain + " a c",
                                "reduce " + chain + " a c"}) {
    SCOPED_TRACE(cmd);
    const Outcome r = atnet(cmd);
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_NE(r.err.find("warning: the angular standard deviation of c relative to a is 35.4°"),
              std::string::npos)
        << r.err;
    const JsonValue j = json(atnet(cmd + " --json"));
    const auto& w = j["warnings"];
    ASSERT_EQ(w.array.size(), 1u);
    // A limit above the answer's σ says nothing (in degrees under --degrees).
    EXPECT_EQ(json(atnet(cmd + " --json --degrees --max-angle-sigma 40"))["warnings"].array.size(), 0u);
  }
  EXPECT_EQ(atnet("query " + chain + " a c --max-angle-sigma -1").code, 2);
  // A dead-reckoned log in a local minimum (the library's simulator, 14° of heading noise).
  atnet::graph::ManhattanOptions mo;
  mo.poses = 1000;
  mo.seed = 1;
  mo.sigma = {0.05, 0.05, 0.25};
  const auto world = atnet::graph::manhattan_world(mo).value();
  const std::string log = (t.path / "local.g2o").string();
  std::ofstream(log) << atnet::io::write_network(world.network, atnet::io::Format::kG2o).value();
  const Outcome q = atnet("query " + log + " 0 999 --init file --json");
  ASSERT_EQ(q.code, 0) << q.err;
  EXPECT_NE(q.err.find("implausible for"), std::string::npos) << q.err;
  bool said = false;
  const JsonValue jq = json(q);  // (not a temporary: the loop keeps a reference into it)
  for (const auto& w : jq["warnings"].array)
    said = said || w.string.find("local minimum") != std::string::npos;
  EXPECT_TRUE(said);
  const Outcome s = atnet("solve " + log + " --init file --json");
  EXPECT_NE(json(s)["warnings"][0].string.find("implausible"), std::string::npos) << s.out;
  for (const std::string init : {"chordal", "auto"}) {  // the default start is the chordal one
    const Outcome chordal = atnet("solve " + log + " --init " + init + " --json");
    EXPECT_EQ(json(chordal)["warnings"].array.size(), 0u) << chordal.out;
  }
}

// chain's numbers against libat: Fig. 1's compound A ⊕ B ⊕ C ⊕ D, then the merge with S^R.
TEST(Cli, ChainJsonMatchesTheAtAlgebra) {
  const std::string file = kData + "/fig1.atn";
  const Outcome r = atnet("chain " + file + " W R1 R2 R3 R4 --merge S --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  auto at = [&](const char* n) { return net.at(*net.find_at(n)).at; };
  atnet::AT2 total;
  const char* names[] = {"A", "B", "C", "D"};
  ASSERT_EQ(j["steps"].array.size(), 4u);
  for (int k = 0; k < 4; ++k) {
    total = atnet::compound(total, at(names[k]));
    expect_json_at(j["steps"][k], total, 1e-12, 1e-12);
  }
  const auto merged = atnet::merge(total, atnet::reverse(at("S"))).value();
  expect_json_at(j["result"], merged, 1e-12, 1e-12);
  EXPECT_EQ(j["result"]["expression"].string, "(A ⊕ B ⊕ C ⊕ D) ⊗ S^R");
  EXPECT_EQ(atnet("chain " + file + " W R2").code, 2);  // no AT between them
}

// solve's estimator options through the command line, each against the library with the same
// options (the Ceres backend against Ceres).
TEST(Cli, SolveOptionsReachTheLibrary) {
  const std::string file = kData + "/manhattan400.g2o";
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  struct Case {
    std::string args;
    atnet::graph::EstimateOptions o;
    bool ceres = false;
  };
  std::vector<Case> cases(6);
  cases[0].args = "";
  cases[1].args = "--init chordal";
  cases[1].o.initialisation = atnet::graph::Initialisation::kChordal;
  cases[2].args = "--algorithm lm --robust cauchy --robust-scale 2";
  cases[2].o.algorithm = atnet::graph::Algorithm::kLevenbergMarquardt;
  cases[2].o.loss = atnet::graph::RobustLoss::kCauchy;
  cases[2].o.loss_scale = 2;
  cases[3].args = "--reference 200";
  cases[3].o.reference = {*net.find_frame("200")};
  cases[4].args = "--backend ceres";
  cases[4].ceres = true;
  cases[5].args = "--threads 1";
  cases[5].o.threads = 1;
  for (const auto& c : cases) {
    SCOPED_TRACE(c.args);
    const Outcome r = atnet("solve " + file + " --json " + c.args);
    if (c.ceres && !ATNET_HAVE_CERES) {  // built without Ceres: refused, saying so
      EXPECT_EQ(r.code, 2);
      EXPECT_NE(r.err.find("built without Ceres"), std::string::npos) << r.err;
      continue;
    }
    ASSERT_EQ(r.code, 0) << r.err;
    const JsonValue j = json(r);
    auto e = atnet::graph::estimate(net, c.o);
    ASSERT_TRUE(e.ok()) << e.error().message;
    if (c.ceres) {
      // Ceres (its own χ², from its cost) reaches the library's optimum. (The test does not link
      // Ceres itself: its Eigen instantiations must not meet the instrumented ones under ASan.)
      EXPECT_NEAR(j["chi2_final"].number, e->chi2_final, 1e-6 * e->chi2_final);
      EXPECT_NEAR(j["chi2_initial"].number, e->chi2_initial, 1e-9 * e->chi2_initial);
      continue;
    }
    EXPECT_NEAR(j["chi2_final"].number, e->chi2_final, 1e-9 * e->chi2_final);
    EXPECT_NEAR(j["chi2_initial"].number, e->chi2_initial, 1e-9 * e->chi2_initial);
    EXPECT_EQ(j["iterations"].number, e->iterations);
  }
  EXPECT_EQ(atnet("solve " + file + " --reference nowhere").code, 2);
  for (const std::string bad : {"0", "1.5", "-2", "many"}) {
    const Outcome r = atnet("solve " + file + " --threads " + bad);
    EXPECT_EQ(r.code, 2) << bad;
    EXPECT_NE(r.err.find("--threads"), std::string::npos) << r.err;
  }
}

// 3-D answers in JSON: a 7-entry mean (x y z qx qy qz qw) and a 6×6 covariance over [δt; δφ].
TEST(Cli, QueryJson3D) {
  TempDir t;
  const std::string file = (t.path / "three.g2o").string();
  std::ofstream(file) << "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
                         "VERTEX_SE3:QUAT 1 1 0 0 0 0 0.0998334 0.9950042\n"
                         "VERTEX_SE3:QUAT 2 2 0.2 0 0 0 0.1986693 0.9800666\n"
                         "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.0998334 0.9950042 "
                         "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400\n"
                         "EDGE_SE3:QUAT 1 2 1 0.1 0 0 0 0.0998334 0.9950042 "
                         "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400\n"
                         "EDGE_SE3:QUAT 0 2 2 0.2 0.05 0 0 0.1986693 0.9800666 "
                         "50 0 0 0 0 0 50 0 0 0 0 50 0 0 0 200 0 0 200 0 200\n";
  const Outcome r = atnet("query " + file + " 0 2 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  ASSERT_EQ(j["mean"].array.size(), 7u);
  ASSERT_EQ(j["covariance"].array.size(), 6u);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose3>>(loaded.value()).network;
  auto e = atnet::graph::estimate(net);
  auto m = atnet::graph::Marginals<atnet::Pose3>::compute(net, e.value());
  const auto rel = m->relative(0, 2).value();
  Eigen::Quaterniond q = rel.mean.q;
  if (q.w() < 0) q.coeffs() = -q.coeffs();  // printed with qw ≥ 0
  const double want[7] = {rel.mean.t.x(), rel.mean.t.y(), rel.mean.t.z(), q.x(), q.y(), q.z(), q.w()};
  for (int i = 0; i < 7; ++i) EXPECT_NEAR(j["mean"][i].number, want[i], 1e-9) << i;
  for (int i = 0; i < 6; ++i)
    for (int k = 0; k < 6; ++k)
      EXPECT_NEAR(j["covariance"][i][k].number, rel.cov(i, k), 1e-9 * rel.cov.norm()) << i << k;
}

// simulate's files: readable, with the counts it prints, and a truth whose ATs are the true
// relations of its poses.
TEST(Cli, SimulateWritesALogAndItsTruth) {
  TempDir t;
  const std::string out = (t.path / "sim.g2o").string();
  const Outcome r = atnet("simulate --poses 300 --seed 5 --out " + out);
  ASSERT_EQ(r.code, 0) << r.err;
  auto log = atnet::io::read_network(out);
  auto truth = atnet::io::read_network((t.path / "sim.truth.g2o").string());
  ASSERT_TRUE(log.ok() && truth.ok());
  const auto& n = std::get<atnet::io::Loaded<atnet::Pose2>>(log.value()).network;
  const auto& tn = std::get<atnet::io::Loaded<atnet::Pose2>>(truth.value()).network;
  EXPECT_EQ(n.frame_count(), 300);
  EXPECT_EQ(tn.at_count(), n.at_count());
  EXPECT_NE(r.out.find("300 poses, " + std::to_string(n.at_count()) + " ATs"), std::string::npos)
      << r.out;
  for (const auto& e : tn.ats()) {
    const auto rel = atnet::between(*tn.frame(e.from).initial, *tn.frame(e.to).initial);
    ASSERT_LT(atnet::minus(rel, e.at.mean).norm(), 1e-9);
  }
  EXPECT_EQ(atnet("simulate --poses 300 --seed 5 --out " + out).code, 2);  // exists: not replaced
  EXPECT_EQ(atnet("simulate --poses 0 --out " + out).code, 2);
}

TEST(CliSharedData, CompareOnARealLog) {
  if (atnet::test::shared_data_dir().empty()) GTEST_SKIP() << "../shared/data not found: skipping";
  const std::string file = atnet::test::shared_file("2d/intel.g2o");
  if (file.empty()) return;
  const Outcome r = atnet("compare " + file + " 0 1727 --samples 20 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue c = json(r);
  std::vector<std::string> names;
  for (const auto& m : c["methods"].array) names.push_back(m["method"].string);
  EXPECT_EQ(names, (std::vector<std::string>{"global", "reduce (auto)",
                                             "reduce (auto, consistent Delta-Y)", "reduce (delete)",
                                             "reduce (delta-y)", "recursive online", "recursive",
                                             "monte carlo"}));
  EXPECT_NE(c["methods"][4]["error"].string.find("does not apply"), std::string::npos);
  expect_json_at(c["methods"][0], library_relative(file, "0", "1727"), 1e-6, 1e-6);
  EXPECT_LT(c["methods"][6]["mahalanobis_to_global"].number, 1e-6);
  EXPECT_GT(c["methods"][5]["mahalanobis_to_global"].number, 1e-6);
  EXPECT_EQ(c["methods"][7]["draws"].number, 20);
  for (int k : {1, 2, 3}) {  // deletion loses information: the reduced answer is less certain
    EXPECT_GT(c["methods"][k]["covariance"][0][0].number, c["methods"][0]["covariance"][0][0].number);
  }
}

TEST(Cli, CompareInfoAndPlot) {
  // Fig. 3 between w and u: auto uses Delta-Y, so deletion alone ("delete C") is a row too.
  const std::string file = kData + "/fig3.atn";
  const JsonValue c = json(atnet("compare " + file + " w u --samples 200 --json"));
  ASSERT_EQ(c["methods"].array.size(), 7u);
  const std::vector<std::string> names = {"global",           "reduce (auto)",
                                          "reduce (auto, consistent Delta-Y)", "reduce (delete)",
                                          "recursive online", "recursive",     "monte carlo"};
  for (std::size_t k = 0; k < names.size(); ++k) EXPECT_EQ(c["methods"][k]["method"].string, names[k]);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  const auto w = *net.find_frame("w"), u = *net.find_frame("u");
  expect_json_at(c["methods"][0], library_relative(file, "w", "u"), 1e-8, 1e-8);
  expect_json_at(c["methods"][1], atnet::graph::reduce(net, w, u)->at, 1e-12, 1e-12);
  {
    atnet::graph::ReduceOptions o;
    o.consistent_delta_y = true;
    expect_json_at(c["methods"][2], atnet::graph::reduce(net, w, u, o)->at, 1e-12, 1e-12);
  }
  // The delete row against "delete C" evaluated by hand: (A ⊕ D) ⊗ (B ⊕ E^R).
  auto at = [&](const char* n) { return net.at(*net.find_at(n)).at; };
  const auto by_hand =
      atnet::merge(atnet::compound(at("A"), at("D")), atnet::compound(at("B"), atnet::reverse(at("E"))))
          .value();
  expect_json_at(c["methods"][3], by_hand, 1e-12, 1e-12);
  EXPECT_GT(c["methods"][1]["mahalanobis_to_global"].number, 0.0);
  EXPECT_LT(c["methods"][5]["mahalanobis_to_global"].number, 1e-6);  // the same optimum
  EXPECT_GT(c["methods"][4]["mahalanobis_to_global"].number, 1e-6);  // the online one is not
  EXPECT_EQ(c["methods"][6]["draws"].number, 200);
  EXPECT_EQ(c["methods"][6]["failed_draws"].number, 0);
  // The Monte Carlo row against the library's network Monte Carlo with the same seed and start
  // (the command line starts a file without vertices from the chordal relaxation).
  atnet::graph::EstimateOptions eo;
  eo.initialisation = atnet::graph::Initialisation::kChordal;
  const auto opt = atnet::graph::estimate(net, eo).value();
  atnet::graph::NetworkMonteCarloOptions mo;
  mo.max_draws = 200;
  mo.seed = 1;
  const auto mc = atnet::graph::network_monte_carlo(net, w, u, mo, opt.poses).value();
  const auto moments = atnet::sample_moments<atnet::Pose2>(
      mc.samples, atnet::between(opt.poses[w], opt.poses[u]));
  expect_json_at(c["methods"][6], moments.at, 1e-9, 1e-9);
  const JsonValue i = json(atnet("info " + kData + "/fig3.atn w u --json"));
  EXPECT_EQ(i["frames"].number, 4);
  EXPECT_FALSE(i["series_parallel"].boolean);
  const Outcome p = atnet("plot " + kData + "/fig3.atn");
  EXPECT_EQ(p.code, 0);
  EXPECT_NE(p.out.find("</svg>"), std::string::npos);
}

}  // namespace

namespace {

// Every file of tests/corpus/bad with the exit code and message it must produce.
TEST(CliCorpus, BadInputsGiveTheirErrors) {
  const fs::path dir = fs::path(ATNET_CORPUS_DIR);
  std::ifstream manifest(dir / "expected.tsv");
  ASSERT_TRUE(manifest) << "no manifest in " << dir;
  int cases = 0;
  for (std::string line; std::getline(manifest, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> f;
    std::size_t start = 0;
    for (std::size_t tab; (tab = line.find('\t', start)) != std::string::npos; start = tab + 1)
      f.push_back(line.substr(start, tab - start));
    f.push_back(line.substr(start));
    ASSERT_GE(f.size(), 3u) << line;
    SCOPED_TRACE(f[0]);
    const std::string path = (dir / f[0]).string();
    const Outcome r = atnet("solve " + path);
    EXPECT_EQ(r.code, std::stoi(f[1])) << r.err;
    if (f.size() > 3 && !f[3].empty()) {
      EXPECT_NE(r.err.find(path + ":" + f[2] + ": "), std::string::npos) << r.err;
      EXPECT_NE(r.err.find(f[3]), std::string::npos) << r.err;
    }
    ++cases;
  }
  EXPECT_GE(cases, 25);
}

// The fuzzer's abort (exit 134): a native record, then g2o records on the same frame names.
TEST(CliCorpus, MixedNativeAndG2oIsAnErrorNotAnAbort) {
  const std::string p = std::string(ATNET_CORPUS_DIR) + "/mixed_native_g2o.atn";
  for (const std::string cmd : {"info ", "solve ", "solve --skip-bad ", "reduce "}) {
    SCOPED_TRACE(cmd);
    const Outcome r = atnet(cmd + p + (cmd == "reduce " ? " 0 1" : ""));
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_NE(r.err.find(p + ":2: EDGE_SE2 is a g2o/TORO record in a native-format file"),
              std::string::npos)
        << r.err;
  }
}

// Overflowing magnitudes (found by fuzz_query): each was an answer of inf/nan with exit 0; the
// readers now refuse them, naming the line, and nothing is printed on stdout.
TEST(CliCorpus, OverflowingMagnitudesAreErrorsNamingTheLine) {
  TempDir t;
  struct Case {
    std::string file, text, command, message;
  };
  const std::vector<Case> cases = {
      {"series.atn",
       "at A w x 1 0 0 sigma 0.1 0.1 0.1\nat B x y -2e206 0 0 sigma 0.1 0.1 0.1\n"
       "at C y u 1 0 0 sigma 0.1 0.1 0.1\n",
       "reduce FILE w u --json", ":2: x '-2e206' is beyond the magnitude a log may hold (1e+09)"},
      {"chain.atn",
       "at A a b 1e8 0 0 sigma 1e145 0.1 0.1\nat B b c 1e8 0 0 sigma 0.1 0.1 0.1\n",
       "chain FILE a b c", ":1: standard deviation '1e145' is beyond the magnitude"},
      {"loop.atn",
       "at A a b 1e154 0 0 sigma 0.1 0.1 0.1\nat B b c 1 0 0 sigma 0.1 0.1 0.1\n"
       "at C a c 1 0 0 sigma 0.1 0.1 0.1\n",
       "compare FILE a c --samples 0", ":1: x '1e154' is beyond the magnitude"},
      {"vertex.g2o",
       "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1e300 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n",
       "solve FILE --json", ":2: x '1e300' is beyond the magnitude"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.file);
    const std::string p = (t.path / c.file).string();
    std::ofstream(p) << c.text;
    std::string cmd = c.command;
    cmd.replace(cmd.find("FILE"), 4, p);
    const Outcome r = atnet(cmd);
    EXPECT_EQ(r.code, 2) << r.err;
    EXPECT_NE(r.err.find(p + c.message), std::string::npos) << r.err;
    // No answer: stdout is empty, or (solve --json, a batch report) the file's error object.
    if (!r.out.empty()) {
      const JsonValue v = json(r);
      EXPECT_NE(v["error"].string.find(p + c.message), std::string::npos) << r.out;
      EXPECT_FALSE(v.has("chi2_final")) << r.out;
    }
  }
}

TEST(CliCorpus, ATenMegabyteLineIsAnErrorNotACrash) {
  TempDir t;
  const std::string p = (t.path / "long.g2o").string();
  std::ofstream(p) << "VERTEX_SE2 0 0 0 " << std::string(10'000'000, '7') << "\n";
  const Outcome r = atnet("solve " + p);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(p + ":1:"), std::string::npos);
  EXPECT_LT(r.err.size(), 1000u);  // the message quotes a bounded excerpt
}

TEST(CliCorpus, DisconnectedNetworksAndUnrelatedFrames) {
  TempDir t;
  const std::string p = (t.path / "two.atn").string();
  std::ofstream(p) << "at A a b 1 0 0 sigma 0.1 0.1 0.01\nat B c d 1 0 0 sigma 0.1 0.1 0.01\n";
  // Solving: the second component is not anchored to the reference.
  const Outcome s = atnet("solve " + p);
  EXPECT_EQ(s.code, 1);
  EXPECT_NE(s.err.find("not connected to the reference frame 'a'"), std::string::npos) << s.err;
  EXPECT_NE(s.err.find("ATs: c, d"), std::string::npos) << s.err;  // the frames named
  // Querying frames in different components: a clear error, either method.
  const Outcome r = atnet("query " + p + " a c --method reduce");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.err.find("different components"), std::string::npos) << r.err;
  const Outcome k = atnet("query " + p + " a b --method recursive");
  EXPECT_EQ(k.code, 1);
  EXPECT_NE(k.err.find("not connected to the reference frame 'a'"), std::string::npos) << k.err;
  // Both components anchored: solving works, the cross-component query still fails.
  const std::string q = (t.path / "anchored.atn").string();
  std::ofstream(q)
      << "fix a c\nat A a b 1 0 0 sigma 0.1 0.1 0.01\nat B c d 1 0 0 sigma 0.1 0.1 0.01\n";
  EXPECT_EQ(atnet("solve " + q).code, 0);
  const Outcome g = atnet("query " + q + " b d");
  EXPECT_EQ(g.code, 1);
  EXPECT_NE(g.err.find("different components"), std::string::npos) << g.err;
  EXPECT_EQ(atnet("query " + q + " a b").code, 0);
}

TEST(CliCorpus, SkipBadSolvesTheRest) {
  TempDir t;
  const std::string p = (t.path / "mixed.g2o").string();
  std::ofstream(p) << "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\n"
                   << "EDGE_SE2 0 1 1 0 0 10 0 0 10 0 10\n"
                   << "EDGE_SE2 1 2 1 0 0 10 3 0 -10 0 10\n"
                   << "EDGE_SE2 1 2 1 0 0 10 0 0 10 0 10\n"
                   << "EDGE_SE2 0 2 2 0 0 10 0 0 10 0 -1\n";
  const Outcome fail = atnet("solve " + p);
  EXPECT_EQ(fail.code, 2);
  EXPECT_NE(fail.err.find("2 in all (lines 5 7)"), std::string::npos) << fail.err;
  const Outcome ok = atnet("solve " + p + " --skip-bad --json");
  EXPECT_EQ(ok.code, 0) << ok.err;
  EXPECT_NE(ok.err.find("skipped: " + p + ":5:"), std::string::npos) << ok.err;
  EXPECT_EQ(json(ok)["ats"].number, 2);
}

}  // namespace

namespace {

TEST(CliSignals, InterruptedBatchLeavesNoPartialOutputAndSaysWhatFinished) {
  TempDir t;
  std::vector<std::string> logs;
  for (int k = 0; k < 6; ++k) {
    const std::string p = (t.path / ("log" + std::to_string(k) + ".g2o")).string();
    ASSERT_EQ(atnet("simulate --poses 30000 --seed " + std::to_string(k + 1) + " --out " + p).code,
              0);
    logs.push_back(p);
  }
  fs::create_directories(t.path / "out");
  const std::string err_file = (t.path / "stderr").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<std::string> args = {ATNET_BINARY, "solve"};
    for (const auto& l : logs) args.push_back(l);
    args.push_back("--out");
    args.push_back((t.path / "out").string());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::FILE* e = std::freopen(err_file.c_str(), "w", stderr);
    (void)e;
    ::execv(ATNET_BINARY, argv.data());
    ::_exit(127);
  }
  // Interrupt once the first result exists.
  for (int i = 0; i < 600 && !fs::exists(t.path / "out" / "log0.g2o.json"); ++i) ::usleep(20000);
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  std::ifstream e(err_file);
  const std::string err((std::istreambuf_iterator<char>(e)), {});
  if (WEXITSTATUS(status) == 0) GTEST_SKIP() << "the batch finished before the signal arrived";
  EXPECT_EQ(WEXITSTATUS(status), 130) << err;
  EXPECT_NE(err.find("interrupted; finished: " + logs[0]), std::string::npos) << err;
  // Every output present is complete (both files of a log, no temporary file left).
  for (const auto& p : fs::directory_iterator(t.path / "out")) {
    EXPECT_EQ(p.path().string().find(".tmp."), std::string::npos) << p.path();
    if (p.path().extension() == ".g2o")
      EXPECT_TRUE(fs::exists(p.path().string() + ".json")) << p.path();
  }
  EXPECT_FALSE(fs::exists(t.path / "out" / "log5.g2o"));
}

// Calibration's closed forms: with one group Förstner's estimate is χ²/dof at the declared
// optimum, and multiplying every information matrix by 4 multiplies it by 4; the written log,
// solved, has χ² equal to its degrees of freedom; --calibrate in solve and query equals using
// that log.
TEST(Cli, CalibrateAgainstClosedFormsAndWritesTheCalibratedLog) {
  TempDir t;
  const std::string log = kData + "/manhattan400.g2o";
  const Outcome one = atnet("calibrate " + log + " --groups all=rest --json");
  ASSERT_EQ(one.code, 0) << one.err;
  const JsonValue c = json(one);
  const JsonValue solved = json(atnet("solve " + log + " --json"));
  const double dof = 3 * 424 - 3 * 399;
  EXPECT_EQ(c["dof"].number, dof);
  ASSERT_TRUE(c["groups"][0]["estimable"].boolean);
  const double s0 = c["groups"][0]["scale"].number;
  EXPECT_NEAR(s0, solved["chi2_final"].number / dof, 1e-6 * s0);
  EXPECT_NEAR(c["groups"][0]["redundancy"].number, dof, 1e-6 * dof);
  EXPECT_LT(c["groups"][0]["ci95"][0].number, s0);
  EXPECT_GT(c["groups"][0]["ci95"][1].number, s0);
  // The same log with every information entry times 4.
  std::ifstream in(log);
  std::ofstream scaled(t.path / "x4.g2o");
  for (std::string line; std::getline(in, line);) {
    std::istringstream ss(line);
    std::vector<std::string> f{std::istream_iterator<std::string>(ss), {}};
    if (!f.empty() && f[0] == "EDGE_SE2") {
      for (size_t k = 6; k < f.size(); ++k) {
        std::ostringstream v;
        v.precision(17);
        v << 4.0 * std::stod(f[k]);
        f[k] = v.str();
      }
    }
    for (size_t k = 0; k < f.size(); ++k) scaled << (k ? " " : "") << f[k];
    scaled << "\n";
  }
  scaled.close();
  const JsonValue c4 = json(atnet("calibrate " + (t.path / "x4.g2o").string() +
                                  " --groups all=rest --json"));
  // (declared 4× more confident: the true covariance is 4× the declared one)
  EXPECT_NEAR(c4["groups"][0]["scale"].number, 4 * s0, 1e-6 * s0);
  // --out: the calibrated log, whose optimum has χ² = dof.
  const std::string cal = (t.path / "cal.g2o").string();
  ASSERT_EQ(atnet("calibrate " + log + " --groups all=rest --out " + cal).code, 0);
  const JsonValue re = json(atnet("solve " + cal + " --json"));
  EXPECT_NEAR(re["chi2_final"].number, dof, 1e-4 * dof);
  EXPECT_EQ(atnet("calibrate " + log + " --out " + cal).code, 2);  // exists
  EXPECT_EQ(atnet("calibrate " + log + " --groups all=rest --out " + cal + " --force").code, 0);
  EXPECT_EQ(atnet("calibrate " + cal + " --out " + cal + " --force").code, 2);  // the input
  // --calibrate on the fly equals the calibrated log.
  const JsonValue cal_query = json(atnet("query " + cal + " 0 399 --json"));
  const Outcome fly = atnet("query " + log + " 0 399 --calibrate --groups all=rest --json");
  ASSERT_EQ(fly.code, 0) << fly.err;
  EXPECT_NE(fly.err.find("calibrated: all x"), std::string::npos) << fly.err;
  const JsonValue q = json(fly);
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(q["covariance"][r][k].number, cal_query["covariance"][r][k].number,
                  1e-6 * std::abs(cal_query["covariance"][r][r].number));
  const JsonValue fly_solve = json(atnet("solve " + log + " --calibrate --groups all=rest --json"));
  EXPECT_NEAR(fly_solve["chi2_final"].number, dof, 1e-4 * dof);
  EXPECT_EQ(json(atnet("compare " + log + " 0 399 --samples 0 --calibrate --json"))["to"].string,
            "399");
  // Bad groups are usage errors.
  const Outcome none = atnet("calibrate " + log + " --groups 'a=consecutive;b=tag:EDGE_SE3:QUAT'");
  EXPECT_EQ(none.code, 2);
  EXPECT_NE(none.err.find("group 'b' (tag:EDGE_SE3:QUAT) matches no AT"), std::string::npos)
      << none.err;
  EXPECT_EQ(atnet("calibrate " + log + " --groups x=sideways").code, 2);
  EXPECT_EQ(atnet("query " + log + " 0 1 --groups all=rest").code, 2);  // without --calibrate
  EXPECT_EQ(atnet("query " + log + " 0 1 --calibrate --groups b=name:zz*").code, 2);
}

// The full-dimensional first-order check and the unscented transform on odometry chains: at 5°
// per step the check fails (on the shape, where the position ellipse alone was not enough to
// tell), at 0.5° it passes; the unscented chain is closer to the Monte Carlo covariance than
// first order; query and chain agree on it; a network with loops is not a chain.
TEST(Cli, FullDimensionalCheckAndUnscentedChains) {
  TempDir t;
  auto write_chain = [&](const std::string& name, double sigma_deg) {
    std::ofstream f(t.path / name);
    f << "dimension 2\nangles degrees\n";
    for (int k = 0; k < 20; ++k)
      f << "at A" << k << " F" << k << " F" << k + 1 << " 1 0 0 sigma 0.05 0.05 " << sigma_deg
        << "\n";
    return (t.path / name).string();
  };
  const std::string coarse = write_chain("c5.atn", 5.0), fine = write_chain("c05.atn", 0.5);
  std::string path;
  for (int k = 0; k <= 20; ++k) path += " F" + std::to_string(k);
  const JsonValue bad = json(atnet("mc " + coarse + " F0 F20 --samples 20000 --json"));
  EXPECT_FALSE(bad["first_order_test"]["passed"].boolean);
  EXPECT_TRUE(bad["non_gaussian"].boolean);
  EXPECT_LT(bad["first_order_test"]["coverage"]["95"].number, 0.8);
  const JsonValue good = json(atnet("mc " + fine + " F0 F20 --samples 20000 --json"));
  EXPECT_TRUE(good["first_order_test"]["passed"].boolean);
  EXPECT_FALSE(good["non_gaussian"].boolean);
  // Unscented against first order, both against the Monte Carlo covariance.
  const JsonValue fo = json(atnet("chain " + coarse + path + " --json"))["result"];
  const Outcome ut_run = atnet("chain " + coarse + path + " --method unscented --json");
  ASSERT_EQ(ut_run.code, 0) << ut_run.err;
  const JsonValue ut = json(ut_run)["result"];
  const JsonValue& mc = bad["monte_carlo"]["covariance"];
  double fo_error = 0, ut_error = 0, norm = 0;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      fo_error += std::pow(fo["covariance"][r][k].number - mc[r][k].number, 2);
      ut_error += std::pow(ut["covariance"][r][k].number - mc[r][k].number, 2);
      norm += std::pow(mc[r][k].number, 2);
    }
  EXPECT_LT(ut_error, 0.5 * fo_error) << std::sqrt(ut_error / norm) << " vs "
                                      << std::sqrt(fo_error / norm);
  const JsonValue q = json(atnet("query " + coarse + " F0 F20 --method unscented --json"));
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(q["covariance"][r][k].number, ut["covariance"][r][k].number, 1e-12);
  const Outcome loops = atnet("query " + kData + "/manhattan400.g2o 0 399 --method unscented");
  EXPECT_EQ(loops.code, 1);
  EXPECT_NE(loops.err.find("not a chain"), std::string::npos) << loops.err;
  // compare puts the full check on its Monte Carlo row and warns.
  const Outcome cmp = atnet("compare " + coarse + " F0 F20 --samples 5000 --json");
  ASSERT_EQ(cmp.code, 0) << cmp.err;
  const JsonValue cj = json(cmp);
  bool found = false;
  for (const auto& m : cj["methods"].array) {
    if (m["method"].string == "monte carlo") {
      found = true;
      EXPECT_FALSE(m["first_order_test"]["passed"].boolean);
    }
  }
  EXPECT_TRUE(found);
  EXPECT_NE(cmp.err.find("first order does not describe the Monte Carlo sample"),
            std::string::npos) << cmp.err;
}

}  // namespace

namespace {

// --outliers on a log with false loop closures planted by the library: the JSON names them by
// their lines in the file, --out writes the log without them (re-solving it gives the same χ²),
// query and replay take the option, and the plain solve's warning points to it.
TEST(Cli, OutliersAreNamedByLineAndLeftOut) {
  TempDir t;
  atnet::graph::ManhattanOptions mo;
  mo.poses = 600;
  mo.loop_closure_probability = 1.0;
  const auto world = atnet::graph::manhattan_world(mo).value();
  atnet::graph::FalseClosureOptions fo;
  fo.fraction = 0.2;
  const auto c = atnet::graph::add_false_closures(world.network, fo).value();
  const std::string log = (t.path / "false.g2o").string();
  std::ofstream(log) << atnet::io::write_network(c.network, atnet::io::Format::kG2o).value();
  const auto read = atnet::io::read_network<atnet::Pose2>(log).value();
  std::set<int> false_lines;
  for (auto k : c.false_ats) false_lines.insert(read.network.at(k).line);

  const Outcome plain = atnet("solve " + log + " --json");
  EXPECT_NE(plain.err.find("the outliers option"), std::string::npos) << plain.err;
  const Outcome r = atnet("solve " + log + " --outliers --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  std::set<int> named;
  for (const auto& o : j["outliers"].array) {
    named.insert(static_cast<int>(o["line"].number));
    EXPECT_GT(o["chi2"].number, o["threshold"].number);
  }
  // Every false one, and at most 2% of the real loop closures (the truncation's own rate: a
  // real AT past the 0.99 quantile of its χ² goes too).
  for (int line : false_lines) EXPECT_TRUE(named.count(line)) << line;
  int real = 0;
  for (int line : named) real += !false_lines.count(line);
  EXPECT_LE(real, std::max(1, world.loop_closures / 50));
  EXPECT_EQ(j["warnings"].array.size(), 0u);
  EXPECT_NE(r.err.find(std::to_string(named.size()) + " false ATs rejected"), std::string::npos)
      << r.err;
  const Outcome text = atnet("solve " + log + " --outliers");
  EXPECT_NE(text.out.find(std::to_string(named.size()) + " outliers rejected"), std::string::npos)
      << text.out;

  const std::string out = (t.path / "out").string();
  ASSERT_EQ(atnet("solve " + log + " --outliers --out " + out).code, 0);
  const auto kept = atnet::io::read_network<atnet::Pose2>(out + "/false.g2o");
  ASSERT_TRUE(kept);
  EXPECT_EQ(kept->network.at_count(), c.network.at_count() - static_cast<int>(named.size()));
  const JsonValue again = json(atnet("solve " + out + "/false.g2o --json"));
  EXPECT_NEAR(again["chi2_final"].number, j["chi2_final"].number, 1e-6 * j["chi2_final"].number);
  const JsonValue report = json([&] {
    Outcome o;
    std::ifstream f(out + "/false.g2o.json");
    o.out.assign(std::istreambuf_iterator<char>(f), {});
    return o;
  }());
  EXPECT_EQ(report["outliers"].array.size(), named.size());

  const Outcome q = atnet("query " + log + " 0 599 --outliers --json");
  ASSERT_EQ(q.code, 0) << q.err;
  EXPECT_EQ(json(q)["outliers"].array.size(), named.size());
  const Outcome rp = atnet("replay " + log + " --outliers --json");
  ASSERT_EQ(rp.code, 0) << rp.err;
  const JsonValue jr = json(rp);
  int online = 0;
  for (const auto& o : jr["outliers"].array) {
    online += false_lines.count(static_cast<int>(o["line"].number));
    EXPECT_GT(o["d2"].number, o["threshold"].number);
  }
  EXPECT_GE(online, static_cast<int>(0.9 * false_lines.size()));
  // The rejected loop closures are in the key rejected too, with their gate's d².
  int listed = 0;
  for (const auto& o : jr["rejected"].array) {
    if (!o["loop_closure"].boolean) continue;
    ++listed;
    EXPECT_GT(o["d2"].number, o["threshold"].number);
  }
  EXPECT_EQ(listed, static_cast<int>(jr["outliers"].array.size()));
  EXPECT_EQ(atnet("replay " + log + " --outliers --outlier-quantile 0.9").code, 2);  // --gate
  EXPECT_EQ(atnet("solve " + log + " --outliers --backend ceres").code, 2);
  const JsonValue jc = json(atnet("compare " + log + " 0 599 --outliers --samples 0 --json"));
  EXPECT_EQ(jc["outliers"].array.size(), named.size());
  EXPECT_EQ(atnet("solve " + log + " --outlier-quantile 0.99").code, 2);  // needs --outliers
  EXPECT_EQ(atnet("solve " + log + " --outliers --outlier-quantile 1.5").code, 2);
}

}  // namespace
