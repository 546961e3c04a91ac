// atnet query against the library: every method, many pairs, 3-D.
#include "cli_support.hpp"

namespace {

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
  // (a coarse online map, re-linearised only when a step passes 2: from the default one, whose
  // loop closures re-linearise as they come, one iteration reaches the optimum)
  const Outcome cut =
      atnet("replay " + file + " --max-iterations 1 --relinearise-threshold 2 --json");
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
  const Outcome q = atnet("query " + file +
                          " 0 399 --method recursive --max-iterations 1 --relinearise-threshold 2 --json");
  ASSERT_EQ(q.code, 0) << q.err;
  EXPECT_TRUE(warned(json(q)));
  const Outcome c = atnet("compare " + file +
                          " 0 399 --samples 0 --max-iterations 1 --relinearise-threshold 2 --json");
  ASSERT_EQ(c.code, 0) << c.err;
  bool recursive_warned = false;
  const JsonValue jcmp = json(c);
  for (const auto& w : jcmp["warnings"].array)
    recursive_warned |= w.string.rfind("recursive: the estimator stopped at its iteration limit", 0) == 0;
  EXPECT_TRUE(recursive_warned) << c.err;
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

}  // namespace
