// atnet reduce and atnet chain against the library and the AT algebra.
#include "cli_support.hpp"

namespace {

TEST(Cli, ReduceJsonGivesThePapersExpression) {
  const Outcome r = atnet("reduce " + kData + "/fig3.atn t v --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  EXPECT_EQ(j["expression"].string, "(A^R \u2295 B) \u2297 C \u2297 (D \u2295 E)");
  EXPECT_EQ(j["kind"].string, "series-parallel");
  const JsonValue d = json(atnet("reduce " + kData + "/fig3.atn w u --json"));
  EXPECT_EQ(d["kind"].string, "delta-y");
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

}  // namespace
