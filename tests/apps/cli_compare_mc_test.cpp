// atnet mc, compare, info and plot: Monte Carlo reproducibility and its pictures, the
// full-dimensional check, unscented chains, compare on a real log.
#include "cli_support.hpp"

namespace {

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
