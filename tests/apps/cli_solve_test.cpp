// atnet solve: outputs written atomically, several files, marginals, the estimator's options,
// --outliers.
#include "cli_support.hpp"

namespace {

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
