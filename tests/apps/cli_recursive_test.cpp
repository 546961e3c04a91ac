// atnet replay and plan: the log's sensings gated, planning against the library.
#include "cli_support.hpp"

namespace {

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

}  // namespace
