// The map service's request handler (atnet/service/map_service.hpp), in-process: its answers
// against closed forms (compounding along a tree) and a second solve of the same ATs, its
// additions and gate, its refusals, its journal across a reopen, and many readers beside a writer
// (also run under ThreadSanitizer: .ci/run).
#include "atnet/service/map_service.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "atnet/approx_transform.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/uncertainty/marginals.hpp"
#include "atnet/io/network_io.hpp"
#include "support/networks.hpp"

namespace {

namespace fs = std::filesystem;
using atnet::AT2;
using atnet::Pose2;
using atnet::service::MapService;
using atnet::service::Reply;
using atnet::service::Request;
using atnet::service::ServiceOptions;
using nlohmann::json;

// A folder of its own per test, removed after.
struct Scratch {
  fs::path dir;
  Scratch() {
    dir = fs::temp_directory_path() /
          ("atnet-service-" + std::to_string(::getpid()) + "-" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Scratch() { fs::remove_all(dir); }
  std::string write(const std::string& name, const std::string& text) const {
    const auto p = dir / name;
    std::ofstream(p) << text;
    return p.string();
  }
};

template <class Pose>
std::string file_of(const atnet::graph::Network<Pose>& net, atnet::io::Format f = atnet::io::Format::kNative) {
  auto t = atnet::io::write_network(net, f);
  EXPECT_TRUE(t) << t.error().message;
  return t.value();
}

Eigen::Matrix3d cov3(double sx, double sy, double st, double rho) {
  Eigen::Matrix3d C;
  C << sx * sx, rho * sx * sy, 0.1 * sx * st, rho * sx * sy, sy * sy, 0.0, 0.1 * sx * st, 0.0, st * st;
  return C;
}

// W → R1 → R2 → R3: a tree, where every estimator's answer is compounding.
struct Chain {
  std::vector<AT2> ats = {{Pose2(1.0, 0.2, 0.3), cov3(0.05, 0.04, 0.02, 0.3)},
                          {Pose2(0.8, -0.1, 0.5), cov3(0.03, 0.06, 0.03, -0.2)},
                          {Pose2(1.2, 0.3, -0.4), cov3(0.04, 0.04, 0.01, 0.1)}};
  atnet::graph::Network<Pose2> net;
  Chain() {
    const char* names[] = {"W", "R1", "R2", "R3"};
    for (auto n : names) net.add_frame(n);
    for (int k = 0; k < 3; ++k) net.add_at("A" + std::to_string(k + 1), k, k + 1, ats[k]);
  }
};

Request get(const std::string& path, std::map<std::string, std::string> q = {}) {
  return Request{"GET", path, std::move(q), "", std::nullopt};
}
Request post(const std::string& path, const std::string& body, std::map<std::string, std::string> q = {}) {
  return Request{"POST", path, std::move(q), body, std::nullopt};
}

json body_of(const Reply& r) {
  json j = json::parse(r.body, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.body;
  return j;
}

Eigen::Vector3d mean3(const json& a) {
  return Eigen::Vector3d(a["mean"][0].get<double>(), a["mean"][1].get<double>(), a["mean"][2].get<double>());
}
Eigen::Matrix3d cov_of(const json& a) {
  Eigen::Matrix3d C;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) C(i, j) = a["covariance"][i][j];
  return C;
}

void expect_at(const json& answer, const AT2& want, double tol, const std::string& what) {
  EXPECT_NEAR(answer["mean"][0].get<double>(), want.mean.x, tol) << what;
  EXPECT_NEAR(answer["mean"][1].get<double>(), want.mean.y, tol) << what;
  EXPECT_NEAR(answer["mean"][2].get<double>(), want.mean.theta(), tol) << what;
  EXPECT_LT((cov_of(answer) - want.cov).cwiseAbs().maxCoeff(), tol) << what;
}

// The batch optimum's AT of b relative to a in `net`, by the library directly: the second solve
// the service's answers are checked against (a failure fails the test and gives a null AT).
AT2 second_solve(const atnet::graph::Network<Pose2>& net, atnet::graph::FrameId a, atnet::graph::FrameId b) {
  auto e = atnet::graph::estimate(net);
  EXPECT_TRUE(e) << (e ? "" : e.error().message);
  if (!e) return {};
  auto m = atnet::graph::Marginals<Pose2>::compute(net, e.value());
  EXPECT_TRUE(m) << (m ? "" : m.error().message);
  if (!m) return {};
  auto r = m->relative(a, b);
  EXPECT_TRUE(r) << (r ? "" : r.error().message);
  return r ? r.value() : AT2{};
}

std::unique_ptr<MapService> open(const std::vector<std::string>& files, const ServiceOptions& o = {}) {
  auto s = MapService::open(files, o);
  EXPECT_TRUE(s) << (s ? "" : s.error().message);
  return s ? std::move(s).value() : nullptr;
}

std::string at_json(const std::string& name, const std::string& from, const std::string& to,
                    const AT2& a, bool gate = true) {
  json j;
  if (!name.empty()) j["name"] = name;
  j["from"] = from, j["to"] = to;
  j["mean"] = {a.mean.x, a.mean.y, a.mean.theta()};
  j["covariance"] = json::array();
  for (int i = 0; i < 3; ++i) j["covariance"].push_back({a.cov(i, 0), a.cov(i, 1), a.cov(i, 2)});
  if (!gate) j["gate"] = false;
  return j.dump(-1, ' ', false, json::error_handler_t::strict);
}

TEST(MapService, ServiceEndpoints) {
  Scratch s;
  Chain c;
  auto svc = open({s.write("chain.atn", file_of(c.net))});
  ASSERT_TRUE(svc);
  auto h = body_of(svc->handle(get("/health")));
  EXPECT_EQ(h["status"], "ok");
  EXPECT_EQ(h["maps"], 1);
  EXPECT_FALSE(body_of(svc->handle(get("/version")))["version"].get<std::string>().empty());
  EXPECT_EQ(body_of(svc->handle(get("/maps"))), json::array({"chain"}));
  auto m = body_of(svc->handle(get("/maps/chain")));
  EXPECT_EQ(m["frames"], 4);
  EXPECT_EQ(m["ats"], 3);
  EXPECT_EQ(m["dimension"], 2);
  const Reply page = svc->handle(get("/"));
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.content_type.find("text/html"), std::string::npos);
  EXPECT_NE(page.body.find("<canvas"), std::string::npos);
  EXPECT_EQ(page.body.find("http://"), std::string::npos) << "the page must not load anything from elsewhere";
  EXPECT_EQ(page.body.find("https://"), std::string::npos);
}

TEST(MapService, EveryMethodAnswersATreeByCompounding) {
  Scratch s;
  Chain c;
  auto svc = open({s.write("chain.atn", file_of(c.net))});
  ASSERT_TRUE(svc);
  const AT2 want = atnet::compound(atnet::compound(c.ats[0], c.ats[1]), c.ats[2]);
  for (const char* method : {"global", "reduce", "recursive", "unscented"}) {
    const Reply r = svc->handle(get("/maps/chain/relative", {{"from", "W"}, {"to", "R3"}, {"method", method}}));
    ASSERT_EQ(r.status, 200) << r.body;
    const json a = body_of(r);
    EXPECT_EQ(a["method"], method);
    EXPECT_EQ(a["from"], "W");
    EXPECT_EQ(a["to"], "R3");
    // (the unscented transform is not first order: its mean and covariance differ at second order)
    expect_at(a, want, std::string(method) == "unscented" ? 2e-3 : 1e-10, method);
  }
  // The reducer's whole answer, and the compared methods (every row's answer compounding).
  const json red = body_of(svc->handle(get("/maps/chain/reduce", {{"from", "W"}, {"to", "R3"}})));
  expect_at(red, want, 1e-10, "reduce endpoint");
  EXPECT_EQ(red["kind"], "series-parallel");
  const json cmp = body_of(svc->handle(get("/maps/chain/compare", {{"from", "W"}, {"to", "R3"}, {"samples", "50"}})));
  ASSERT_TRUE(cmp.contains("methods")) << cmp.dump();
  int rows = 0;
  for (const auto& m : cmp["methods"]) {
    if (!m.contains("mean") || m["method"] == "monte carlo") continue;
    expect_at(m, want, 1e-8, m["method"].get<std::string>());
    ++rows;
  }
  EXPECT_GE(rows, 3);
  // Many pairs in one request, in the order asked; the reverse pair is the reversal.
  const Reply r = svc->handle(post("/maps/chain/relative", R"([["W","R3"],["R3","W"],["R1","R2"]])"));
  ASSERT_EQ(r.status, 200) << r.body;
  const json l = body_of(r);
  ASSERT_EQ(l.size(), 3u);
  expect_at(l[0], want, 1e-10, "W R3");
  expect_at(l[1], atnet::reverse(want), 1e-10, "R3 W");
  expect_at(l[2], c.ats[1], 1e-10, "R1 R2");
  // degrees and confidence as the command line's --degrees and --confidence
  const json d = body_of(svc->handle(
      get("/maps/chain/relative", {{"from", "W"}, {"to", "R3"}, {"degrees", "1"}, {"confidence", "0.5"}})));
  EXPECT_NEAR(d["mean"][2].get<double>(), want.mean.theta() * 180.0 / M_PI, 1e-9);
  EXPECT_EQ(d["ellipse"]["confidence"], 0.5);
}

TEST(MapService, AMotionExtendsTheMapForEveryMethod) {
  Scratch s;
  Chain c;
  auto svc = open({s.write("chain.atn", file_of(c.net))});
  ASSERT_TRUE(svc);
  const AT2 step{Pose2(0.5, 0.1, 0.2), cov3(0.02, 0.03, 0.01, 0.0)};
  const Reply r = svc->handle(post("/maps/chain/ats", at_json("M", "R3", "R4", step)));
  ASSERT_EQ(r.status, 200) << r.body;
  const json rep = body_of(r);
  EXPECT_EQ(rep["kind"], "motion");
  EXPECT_EQ(rep["applied"], true);
  EXPECT_EQ(rep["frames"], 5);
  EXPECT_EQ(rep["version"], 1);
  const AT2 want = atnet::compound(atnet::compound(atnet::compound(c.ats[0], c.ats[1]), c.ats[2]), step);
  for (const char* method : {"global", "reduce", "recursive"}) {
    const json a = body_of(svc->handle(get("/maps/chain/relative", {{"from", "W"}, {"to", "R4"}, {"method", method}})));
    expect_at(a, want, 1e-10, method);
  }
  // A motion given backwards (the new frame at its start) is the same relation reversed.
  ASSERT_EQ(svc->handle(post("/maps/chain/ats", at_json("", "R5", "R4", atnet::reverse(step)))).status, 200);
  const json b = body_of(svc->handle(get("/maps/chain/relative", {{"from", "R4"}, {"to", "R5"}})));
  expect_at(b, step, 1e-10, "R4 R5");
  EXPECT_EQ(body_of(svc->handle(get("/maps/chain")))["frames"], 6);
}

TEST(MapService, ASensingPassesTheGateOrChangesNothing) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 40, so.loop_closures = 8;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  auto svc = open({s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o))});
  ASSERT_TRUE(svc);
  const auto ask = [&](const char* method) {
    return svc->handle(post("/maps/walk/relative", R"([["0","39"],["5","30"]])", {{"method", method}})).body;
  };
  const std::string global0 = ask("global"), recursive0 = ask("recursive");
  // A false sensing (metres off): rejected, named, and nothing changes.
  const AT2 wrong{Pose2(9.0, 9.0, 2.0), cov3(0.05, 0.05, 0.02, 0.0)};
  const json rej = body_of(svc->handle(post("/maps/walk/ats", at_json("glitch", "39", "0", wrong))));
  EXPECT_EQ(rej["kind"], "sensing");
  EXPECT_EQ(rej["applied"], false);
  EXPECT_GT(rej["d2"].get<double>(), rej["threshold"].get<double>());
  EXPECT_EQ(rej["version"], 0);
  EXPECT_EQ(ask("global"), global0);
  const json rec = body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "39"}, {"method", "recursive"}})));
  bool named = false;
  for (const auto& x : rec["rejected"]) named |= x["name"] == "glitch";
  EXPECT_TRUE(named) << rec["rejected"].dump();
  EXPECT_EQ(body_of(svc->handle(get("/maps/walk")))["rejected_additions"], 1);
  // (the same answers; only the list of rejected sensings has grown)
  auto without_rejected = [](const std::string& text) {
    json l = json::parse(text);
    for (auto& a : l) a.erase("rejected");
    return l;
  };
  EXPECT_EQ(without_rejected(ask("recursive")), without_rejected(recursive0))
      << "a rejected sensing left the recursive map changed";
  // The true relation, well measured: accepted, and the answer is the batch optimum of the
  // network with it (a second solve, built here).
  const AT2 right{atnet::between(syn.truth[39], syn.truth[0]), cov3(0.02, 0.02, 0.01, 0.1)};
  const json acc = body_of(svc->handle(post("/maps/walk/ats", at_json("closure", "39", "0", right))));
  EXPECT_EQ(acc["applied"], true) << acc.dump();
  EXPECT_LE(acc["d2"].get<double>(), acc["threshold"].get<double>());
  auto net = syn.network;
  ASSERT_TRUE(net.add_at("closure", 39, 0, right));
  const AT2 want = second_solve(net, 0, 39);
  const json g = body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "39"}})));
  expect_at(g, want, 1e-7, "global after the closure");
  // The recursive map after the closure: the same optimum to the accuracy of one
  // re-linearisation's threshold (its mean), and the closure shrank the uncertainty.
  const json r = body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "39"}, {"method", "recursive"}})));
  EXPECT_LT((mean3(r) - want.mean.vector()).norm(), 1e-2);
  const json before = json::parse(recursive0)[0];
  EXPECT_LT(cov_of(r).trace(), cov_of(before).trace());
  // An ungated AT between known frames is taken as it is.
  const json un = body_of(svc->handle(post("/maps/walk/ats", at_json("forced", "10", "0", wrong, false))));
  EXPECT_EQ(un["kind"], "measurement");
  EXPECT_EQ(un["applied"], true);
}

// Several sensings of one relation in one request go through the gate together (Section 6.2):
// each gated alone, those that pass merged; a glitch beside good ones is rejected alone, and the
// good ones land as the batch optimum of the network with them; the group survives a reopen.
TEST(MapService, SensingsOfOneRelationAreGatedEachThenMerged) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 40, so.loop_closures = 8;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  const std::string file = s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o));
  ServiceOptions o;
  o.state_dir = (s.dir / "state").string();
  const AT2 good1{atnet::between(syn.truth[39], syn.truth[3]), cov3(0.03, 0.03, 0.01, 0.1)};
  const AT2 good2{atnet::compose(good1.mean, Pose2(0.01, -0.01, 0.002)), cov3(0.04, 0.03, 0.012, 0.0)};
  const AT2 glitch{atnet::compose(good1.mean, Pose2(6.0, -4.0, 1.0)), cov3(0.03, 0.03, 0.01, 0.0)};
  std::string answer;
  {
    auto svc = open({file}, o);
    ASSERT_TRUE(svc);
    const json r = body_of(svc->handle(post("/maps/walk/ats", "[" + at_json("g1", "39", "3", good1) + "," +
                                                             at_json("bad", "39", "3", glitch) + "," +
                                                             at_json("g2", "39", "3", good2) + "]")));
    ASSERT_TRUE(r.is_array()) << r.dump();
    ASSERT_EQ(r.size(), 3u);
    EXPECT_EQ(r[0]["applied"], true) << r.dump();
    EXPECT_EQ(r[1]["applied"], false);
    EXPECT_GT(r[1]["d2"].get<double>(), r[1]["threshold"].get<double>());
    EXPECT_EQ(r[2]["applied"], true);
    EXPECT_EQ(r[0]["merged"], 2);
    EXPECT_EQ(r[2]["version"], 2);
    auto net = syn.network;
    ASSERT_TRUE(net.add_at("g1", 39, 3, good1));
    ASSERT_TRUE(net.add_at("g2", 39, 3, good2));
    const Reply g = svc->handle(get("/maps/walk/relative", {{"from", "3"}, {"to", "39"}}));
    expect_at(body_of(g), second_solve(net, 3, 39), 1e-7, "after the merged pair");
    answer = g.body;
  }
  auto svc = open({file}, o);
  ASSERT_TRUE(svc);
  EXPECT_EQ(svc->handle(get("/maps/walk/relative", {{"from", "3"}, {"to", "39"}})).body, answer);
}

// A motion to a new frame and a sensing of the same relation in one request: the motion extends
// the map, and the sensing is then gated on its own against the map's prediction (not merged
// with the motion, which passed no gate).
TEST(MapService, AMotionAndASensingOfItsRelationAreNotOneGroup) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 30, so.loop_closures = 5;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  auto svc = open({s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o))});
  ASSERT_TRUE(svc);
  const AT2 motion{Pose2(0.5, 0.0, 0.02), cov3(0.02, 0.02, 0.01, 0.0)};
  const AT2 sensing{Pose2(0.52, 0.01, 0.02), cov3(0.01, 0.01, 0.005, 0.0)};
  const json r = body_of(svc->handle(post("/maps/walk/ats", "[" + at_json("m", "29", "30", motion) +
                                                              "," + at_json("s", "29", "30", sensing) + "]")));
  ASSERT_TRUE(r.is_array() && r.size() == 2u) << r.dump();
  EXPECT_EQ(r[0]["kind"], "motion") << r.dump();
  EXPECT_EQ(r[1]["kind"], "sensing") << r.dump();
  EXPECT_EQ(r[1]["applied"], true) << r.dump();
  EXPECT_FALSE(r[0].contains("merged")) << r.dump();
  // the sensing's gate: its innovation against the prediction 29 → 30 after the motion alone
  // (the motion itself: mean and covariance), ν = z − prediction, with covariance motion + sensing
  const Eigen::Vector3d v(sensing.mean.x - motion.mean.x, sensing.mean.y - motion.mean.y,
                          sensing.mean.theta() - motion.mean.theta());
  const double d2 = v.dot((motion.cov + sensing.cov).inverse() * v);
  EXPECT_NEAR(r[1]["d2"].get<double>(), d2, 1e-2 * d2 + 1e-6) << r.dump();
  // Two sensings from one frame of two relations: each gated on its own, neither merged.
  const Pose2 to3 = atnet::between(syn.truth[29], syn.truth[3]);
  const Pose2 to7 = atnet::between(syn.truth[29], syn.truth[7]);
  const json t = body_of(svc->handle(post(
      "/maps/walk/ats", "[" + at_json("a", "29", "3", AT2{to3, cov3(0.03, 0.03, 0.01, 0.0)}) + "," +
                            at_json("b", "29", "7", AT2{to7, cov3(0.03, 0.03, 0.01, 0.0)}) + "]")));
  ASSERT_TRUE(t.is_array() && t.size() == 2u) << t.dump();
  for (const auto& k : t) {
    EXPECT_EQ(k["kind"], "sensing") << t.dump();
    EXPECT_FALSE(k.contains("merged")) << t.dump();
  }
  EXPECT_NE(t[0]["d2"], t[1]["d2"]) << t.dump();
  // A covariance positive definite but conditioned past 1e15 (eigenvalues 1 and 1e-16) is refused.
  const Reply bad = svc->handle(post("/maps/walk/ats", at_json("c", "29", "3", AT2{to3, Eigen::Matrix3d(Eigen::Vector3d(1.0, 1.0, 1e-16).asDiagonal())})));
  EXPECT_EQ(bad.status, 400) << bad.body;
  EXPECT_NE(bad.body.find("condition"), std::string::npos) << bad.body;
}

// A range-bearing sensing (Appendix B) through the recursive estimator's gate: the true range
// and bearing is taken and narrows the recursive answer; a wrong one is rejected; one from a
// frame not in the map, or of the wrong size, is refused.
TEST(MapService, RangeBearingSensingsGoThroughTheGate) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 30, so.loop_closures = 0;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  auto svc = open({s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o))});
  ASSERT_TRUE(svc);
  const auto rel = [&] {
    return body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "29"}, {"method", "recursive"}})));
  };
  const json before = rel();
  const Eigen::Vector2d p = atnet::between(syn.truth[29], syn.truth[0]).translation();
  const double range = p.norm(), bearing = std::atan2(p.y(), p.x());
  auto sensing = [&](double r, double b, const char* name) {
    return "{\"name\":\"" + std::string(name) + "\",\"from\":\"29\",\"to\":\"0\",\"range_bearing\":[" +
           std::to_string(r) + "," + std::to_string(b) + "],\"covariance\":[[0.0004,0],[0,0.0001]]}";
  };
  const json wrong = body_of(svc->handle(post("/maps/walk/ats", sensing(range + 5.0, bearing + 1.0, "far"))));
  EXPECT_EQ(wrong["kind"], "range-bearing sensing");
  EXPECT_EQ(wrong["applied"], false) << wrong.dump();
  const json right = body_of(svc->handle(post("/maps/walk/ats", sensing(range, bearing, "near"))));
  EXPECT_EQ(right["applied"], true) << right.dump();
  const json after = rel();
  const double narrowed = cov_of(after).topLeftCorner(2, 2).trace(), was = cov_of(before).topLeftCorner(2, 2).trace();
  EXPECT_LT(narrowed, 0.5 * was);
  // the batch estimator does not use it, and says so
  const json g = body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "29"}})));
  bool said = false;
  for (const auto& w : g["warnings"]) said |= w.get<std::string>().find("range-bearing") != std::string::npos;
  EXPECT_TRUE(said) << g["warnings"].dump();
  EXPECT_EQ(svc->handle(post("/maps/walk/ats", "{\"from\":\"29\",\"to\":\"new\",\"range_bearing\":[1,0],"
                                               "\"covariance\":[[1,0],[0,1]]}")).status, 404);
  EXPECT_EQ(svc->handle(post("/maps/walk/ats", "{\"from\":\"29\",\"to\":\"0\",\"range_bearing\":[1,0,0],"
                                               "\"covariance\":[[1,0],[0,1]]}")).status, 400);
  EXPECT_EQ(svc->handle(post("/maps/walk/ats", "{\"from\":\"29\",\"to\":\"0\",\"range_bearing\":[-1,0],"
                                               "\"covariance\":[[1,0],[0,1]]}")).status, 400);
}

// Served with the solve's --outliers: a planted false loop closure is left out of the map, named
// in every batch answer (key "outliers", as the command line's) and drawn by the viewer as one.
TEST(MapService, FalseATsLeftOutAreNamedAndDrawn) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 60, so.loop_closures = 15;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  ASSERT_TRUE(syn.network.add_at("false", 50, 10, AT2{Pose2(8.0, -6.0, 2.0), cov3(0.05, 0.05, 0.02, 0.0)}));
  ServiceOptions o;
  o.solve.outliers = true;
  auto svc = open({s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o))}, o);
  ASSERT_TRUE(svc);
  const json a = body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "59"}})));
  ASSERT_TRUE(a.contains("outliers")) << a.dump();
  bool named = false;
  for (const auto& x : a["outliers"]) named |= x["from"] == "50" && x["to"] == "10";
  EXPECT_TRUE(named) << a["outliers"].dump();
  const json v = body_of(svc->handle(get("/maps/walk/view")));
  ASSERT_EQ(v["outliers"].size(), a["outliers"].size());
  bool drawn = false;
  for (const auto& x : v["outliers"]) drawn |= x[0] == "50" && x[1] == "10";
  EXPECT_TRUE(drawn);
  EXPECT_EQ(v["ats"].size(), syn.network.at_count() - a["outliers"].size()) << "the false ATs are not the map's";
  // and the answer is that of the network without them (a second solve)
  atnet::graph::Network<Pose2> net;
  for (const auto& f : syn.network.frames()) net.add_frame(f.name, f.initial);
  for (const auto& e : syn.network.ats()) {
    bool left_out = false;
    for (const auto& x : a["outliers"])
      left_out |= x["from"] == syn.network.frame(e.from).name && x["to"] == syn.network.frame(e.to).name;
    if (!left_out) ASSERT_TRUE(net.add_at(e.name, e.from, e.to, e.at));
  }
  expect_at(a, second_solve(net, 0, 59), 1e-6, "without the false ATs");
}

TEST(MapService, BadRequestsAreRefusedAndChangeNothing) {
  Scratch s;
  Chain c;
  ServiceOptions o;
  o.max_body = 4096;
  auto svc = open({s.write("chain.atn", file_of(c.net))}, o);
  ASSERT_TRUE(svc);
  const std::string good = at_json("", "R3", "R4", c.ats[0]);
  const std::string before = svc->handle(post("/maps/chain/relative", R"([["W","R3"],["R1","R2"]])")).body;
  const std::string summary = svc->handle(get("/maps/chain")).body;
  struct Case {
    Request request;
    int status;
    std::string says;
  };
  const std::string not_pd = R"({"from":"R3","to":"R4","mean":[1,0,0],"covariance":[[1,0,0],[0,-1,0],[0,0,1]]})";
  const std::string asym = R"({"from":"R3","to":"R4","mean":[1,0,0],"covariance":[[1,0.5,0],[0,1,0],[0,0,1]]})";
  const std::vector<Case> cases = {
      {post("/maps/chain/ats", "{\"from\": \"R3\", "), 400, "not JSON"},
      {post("/maps/chain/ats", not_pd), 400, "not positive"},
      {post("/maps/chain/ats", asym), 400, "not symmetric"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1,0,0],"covariance":[[1e13,0,0],[0,1,0],[0,0,1]]})"), 400, "eigenvalues run from"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1e12,0,0],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "mean[0]"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1,0],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "mean"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1,0,"x"],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "mean[2]"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1,0,1e999],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "out of range"},
      {post("/maps/chain/ats", R"({"to":"R4","mean":[1,0,0],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "from"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R3","mean":[1,0,0],"covariance":[[1,0,0],[0,1,0],[0,0,1]]})"), 400, "same frame"},
      {post("/maps/chain/ats", R"({"from":"R3","to":"R4","mean":[1,0,0],"covariance":[[1,0,0],[0,1,0],[0,0,1]],"extra":1})"), 400, "extra"},
      {post("/maps/chain/ats", at_json("", "X", "Y", c.ats[0])), 404, "neither"},
      {post("/maps/chain/ats", at_json("A1", "R3", "R4", c.ats[0])), 400, "already has an AT named 'A1'"},
      {post("/maps/chain/ats", "[" + good + "," + not_pd + "]"), 400, "AT 2 of the request"},
      {post("/maps/chain/ats", "[]"), 400, "empty"},
      {post("/maps/chain/ats", "42"), 400, "object"},
      {post("/maps/chain/ats", std::string(5000, ' ')), 413, "bytes"},
      {post("/maps/chain/relative", R"([["W"]])"), 400, "pair 1"},
      {post("/maps/chain/relative", R"({"from":"W"})"), 400, "list"},
      {get("/maps/chain/relative", {{"from", "W"}, {"to", "nowhere"}}), 404, "no frame named 'nowhere'"},
      {get("/maps/chain/relative", {{"from", "W"}}), 400, "to=FRAME"},
      {get("/maps/chain/relative", {{"from", "W"}, {"to", "R1"}, {"method", "magic"}}), 400, "method"},
      {get("/maps/chain/relative", {{"from", "W"}, {"to", "R1"}, {"confidence", "2"}}), 400, "confidence"},
      {get("/maps/nothere/relative", {{"from", "W"}, {"to", "R1"}}), 404, "no map named"},
      {get("/maps/chain/reduce", {{"from", "W"}}), 400, "reduce needs from=FRAME and to=FRAME"},
      {get("/maps/chain/reduce", {{"from", "W"}, {"to", "R1"}, {"strategy", "guess"}}), 400, "strategy"},
      {get("/maps/chain/reduce", {{"from", "W"}, {"to", "Q"}}), 404, "no frame named 'Q'"},
      {get("/maps/chain/compare", {{"from", "W"}, {"to", "R1"}, {"samples", "1e9"}}), 400, "samples"},
      {get("/maps/chain/compare", {{"from", "W"}, {"to", "R1"}, {"seconds", "600"}}), 400, "seconds"},
      {get("/maps/chain/compare", {{"from", "W"}, {"to", "R1"}, {"seed", "-1"}}), 400, "seed"},
      {post("/maps/chain/compare", ""), 405, "GET"},
      {get("/maps/chain/ats"), 405, "POST"},
      {post("/maps", ""), 405, "GET"},
      {get("/nowhere"), 404, "no such path"},
      {Request{"DELETE", "/maps/chain", {}, "", std::nullopt}, 405, ""},
  };
  for (const auto& k : cases) {
    const Reply r = svc->handle(k.request);
    EXPECT_EQ(r.status, k.status) << k.request.method << " " << k.request.path << " " << k.request.body.substr(0, 80) << " → " << r.body;
    const json j = body_of(r);
    ASSERT_TRUE(j.contains("error")) << r.body;
    EXPECT_NE(j["error"].get<std::string>().find(k.says), std::string::npos) << j["error"] << " does not say " << k.says;
  }
  EXPECT_EQ(svc->handle(post("/maps/chain/relative", R"([["W","R3"],["R1","R2"]])")).body, before);
  EXPECT_EQ(svc->handle(get("/maps/chain")).body, summary) << "a refused request changed the map";
}

// Names the map gives never collide with the request's own, and a refused request does not move
// them on.
TEST(MapService, GivenNamesAreTheRequestsAndRefusalsDoNotUseThemUp) {
  Scratch s;
  Chain c;
  auto svc = open({s.write("chain.atn", file_of(c.net))});
  ASSERT_TRUE(svc);
  const std::string bad = at_json("", "X", "Y", c.ats[0]);
  EXPECT_EQ(svc->handle(post("/maps/chain/ats", "[" + at_json("", "R3", "R4", c.ats[0]) + "," + bad + "]")).status, 404);
  const json r = body_of(svc->handle(post("/maps/chain/ats", "[" + at_json("", "R3", "R4", c.ats[0]) + "," +
                                                           at_json("added1", "R4", "R5", c.ats[1]) + "]")));
  ASSERT_TRUE(r.is_array()) << r.dump();
  EXPECT_EQ(r[0]["name"], "added2") << "the given name skips the request's own";
  EXPECT_EQ(r[1]["name"], "added1");
  EXPECT_EQ(r[1]["applied"], true);
  EXPECT_EQ(body_of(svc->handle(get("/maps/chain")))["ats"], 5);
  const json next = body_of(svc->handle(post("/maps/chain/ats", at_json("", "R5", "R6", c.ats[2]))));
  EXPECT_EQ(next["name"], "added3");
}

TEST(MapService, WritesNeedTheTokenWhenThereIsOne) {
  Scratch s;
  Chain c;
  ServiceOptions o;
  o.token = "sesame";
  auto svc = open({s.write("chain.atn", file_of(c.net))}, o);
  ASSERT_TRUE(svc);
  Request r = post("/maps/chain/ats", at_json("", "R3", "R4", c.ats[0]));
  EXPECT_EQ(svc->handle(r).status, 401);
  r.token = "wrong";
  EXPECT_EQ(svc->handle(r).status, 401);
  EXPECT_EQ(body_of(svc->handle(get("/maps/chain")))["frames"], 4);
  r.token = "sesame";
  EXPECT_EQ(svc->handle(r).status, 200);
  EXPECT_EQ(svc->handle(get("/maps/chain/relative", {{"from", "W"}, {"to", "R4"}})).status, 200)
      << "reads need no token";
}

TEST(MapService, TheJournalRebuildsTheMapAndRefusesWhatIsNotItsOwn) {
  Scratch s;
  Chain c;
  const std::string file = s.write("chain.atn", file_of(c.net));
  ServiceOptions o;
  o.state_dir = (s.dir / "state").string();
  const AT2 step{Pose2(0.5, 0.1, 0.2), cov3(0.02, 0.03, 0.01, 0.0)};
  const AT2 closure = atnet::reverse(atnet::compound(atnet::compound(c.ats[1], c.ats[2]), step));
  std::string answers;
  const std::string pairs = R"([["W","R4"],["R1","R4"],["W","R2"]])";
  {
    auto svc = open({file}, o);
    ASSERT_TRUE(svc);
    ASSERT_EQ(svc->handle(post("/maps/chain/ats", at_json("M", "R3", "R4", step))).status, 200);
    const json k = body_of(svc->handle(post("/maps/chain/ats", at_json("K", "R4", "R1", closure))));
    ASSERT_EQ(k["applied"], true) << k.dump();
    answers = svc->handle(post("/maps/chain/relative", pairs)).body;
    // A second service on the same state folder is refused while this one holds it.
    auto second = MapService::open({file}, o);
    ASSERT_FALSE(second);
    EXPECT_NE(second.error().message.find("in use"), std::string::npos) << second.error().message;
  }
  const std::string journal = (s.dir / "state" / "chain.journal").string();
  {
    auto svc = open({file}, o);
    ASSERT_TRUE(svc);
    EXPECT_EQ(svc->handle(post("/maps/chain/relative", pairs)).body, answers);
    EXPECT_EQ(body_of(svc->handle(get("/maps/chain")))["ats"], 5);
  }
  // A torn last line (a crash in the middle of a write) is dropped; the rest is kept.
  { std::ofstream(journal, std::ios::app) << "0123456789abcdef {\"name\":\"half"; }
  // (reopened: the same answers, and a note that says what was dropped)
  auto reopens_dropping = [&](const std::string& what) {
    std::vector<std::string> notes;
    auto svc = MapService::open({file}, o, [&](const std::string& n) { notes.push_back(n); });
    ASSERT_TRUE(svc) << what << ": " << svc.error().message;
    EXPECT_EQ((*svc)->handle(post("/maps/chain/relative", pairs)).body, answers) << what;
    bool said = false;
    for (const auto& n : notes) said |= n.find("dropped") != std::string::npos;
    EXPECT_TRUE(said) << what;
  };
  reopens_dropping("a torn last line");
  // ... and so is a last line whose newline reached the disk but not all of its bytes (its check
  // fails): the writes of a line that a crash interrupted may land in any order.
  { std::ofstream(journal, std::ios::app) << "0123456789abcdef {\"name\":\"whole\"}\n"; }
  reopens_dropping("a last line with its newline but a failed check");
  // what is added after the drop is not glued to the torn bytes: it survives the next reopen
  {
    auto svc = open({file}, o);
    ASSERT_TRUE(svc);
    ASSERT_EQ(svc->handle(post("/maps/chain/ats", at_json("after", "R4", "R5", step))).status, 200);
    answers = svc->handle(post("/maps/chain/relative", pairs)).body;
  }
  {
    auto svc = open({file}, o);
    ASSERT_TRUE(svc);
    EXPECT_EQ(body_of(svc->handle(get("/maps/chain")))["ats"], 6);
    EXPECT_EQ(svc->handle(post("/maps/chain/relative", pairs)).body, answers);
  }
  // Damage before the end is not a crash: refused, the journal left as it is.
  std::string text;
  {
    std::ifstream in(journal);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  std::string damaged = text;
  damaged[damaged.find("\"M\"") + 1] = 'N';  // (in the first record's line)
  { std::ofstream(journal, std::ios::trunc) << damaged; }
  auto refused = MapService::open({file}, o);
  ASSERT_FALSE(refused);
  EXPECT_NE(refused.error().message.find("chain.journal:2: damaged"), std::string::npos) << refused.error().message;
  {
    std::ifstream in(journal);
    EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), damaged) << "the journal was changed";
  }
  // A file in the journal's place whose one line is not a header record is not a torn journal
  // but another file: refused and left as it is (not started afresh over).
  { std::ofstream(journal, std::ios::trunc) << "my notes, not a journal\n"; }
  auto foreign = MapService::open({file}, o);
  ASSERT_FALSE(foreign);
  EXPECT_NE(foreign.error().message.find("not an atnet journal"), std::string::npos) << foreign.error().message;
  {
    std::ifstream in(journal);
    EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), "my notes, not a journal\n");
  }
  { std::ofstream(journal, std::ios::trunc) << text; }
  // The journal of another version of the file is refused.
  std::ofstream(file, std::ios::app) << "# edited\n";
  auto other = MapService::open({file}, o);
  ASSERT_FALSE(other);
  EXPECT_NE(other.error().message.find("changed"), std::string::npos) << other.error().message;
}

TEST(MapService, ThreeDimensionalMapsAnswerAndGrow) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 20, so.loop_closures = 4;
  auto syn = atnet::test::synthetic_network<atnet::Pose3>(so);
  auto svc = open({s.write("cube.g2o", file_of(syn.network, atnet::io::Format::kG2o))});
  ASSERT_TRUE(svc);
  const json a = body_of(svc->handle(get("/maps/cube/relative", {{"from", "0"}, {"to", "19"}})));
  EXPECT_EQ(a["mean"].size(), 7u);
  EXPECT_TRUE(a.contains("ellipsoid"));
  json add = {{"from", "19"}, {"to", "20"}, {"mean", {1, 0, 0, 0, 0, std::sin(0.1), std::cos(0.1)}},
              {"covariance", json::array()}};
  for (int i = 0; i < 6; ++i) {
    json row = json::array();
    for (int j = 0; j < 6; ++j) row.push_back(i == j ? 0.01 : 0.0);
    add["covariance"].push_back(row);
  }
  const json r = body_of(svc->handle(post("/maps/cube/ats", add.dump())));
  EXPECT_EQ(r["kind"], "motion") << r.dump();
  const json b = body_of(svc->handle(get("/maps/cube/relative", {{"from", "19"}, {"to", "20"}})));
  EXPECT_NEAR(b["mean"][0].get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(b["mean"][5].get<double>(), std::sin(0.1), 1e-9);
  add["mean"][6] = 0.5;  // not a unit quaternion
  add["to"] = "21";
  EXPECT_EQ(svc->handle(post("/maps/cube/ats", add.dump())).status, 400);
}

// Readers hammer the map while a writer adds motions and loop closures: every reply is of one
// version of the map — within one reply, the means compose (A→C = A→B ⊕ B→C exactly for one set
// of poses), which an answer mixing two versions would break. With `aside`, the recursive map
// re-linearises on a second thread (RecursiveOptions::refactor_aside_nonzeros) while it answers.
void readers_see_one_consistent_map(bool aside) {
  Scratch s;
  atnet::test::SyntheticOptions so;
  so.frames = 60, so.loop_closures = 10;
  auto syn = atnet::test::synthetic_network<Pose2>(so);
  ServiceOptions o;
  if (aside) {
    o.solve.recursive.refactor_aside_nonzeros = 0;
    o.solve.recursive.threads = 2;
    o.solve.recursive.relinearise_threshold = 0.0;  // wanted at every look
    o.solve.recursive.relinearise_interval = 1;
  }
  auto svc = open({s.write("walk.g2o", file_of(syn.network, atnet::io::Format::kG2o))}, o);
  ASSERT_TRUE(svc);
  std::atomic<bool> done{false};
  std::atomic<int> answered{0}, failures{0};
  auto reader = [&](int seed, const char* method) {
    std::mt19937 rng(seed);
    while (!done) {
      const int a = rng() % 60, b = rng() % 60, c = rng() % 60;
      const std::string body = "[[\"" + std::to_string(a) + "\",\"" + std::to_string(b) + "\"],[\"" +
                               std::to_string(b) + "\",\"" + std::to_string(c) + "\"],[\"" +
                               std::to_string(a) + "\",\"" + std::to_string(c) + "\"]]";
      const Reply r = svc->handle(post("/maps/walk/relative", body, {{"method", method}}));
      if (r.status != 200) {
        ++failures;
        continue;
      }
      const json l = json::parse(r.body);
      const Pose2 ab(mean3(l[0])), bc(mean3(l[1])), ac(mean3(l[2]));
      const Pose2 composed = atnet::compose(ab, bc);
      const double err = std::hypot(composed.x - ac.x, composed.y - ac.y) +
                         std::abs(std::remainder(composed.theta() - ac.theta(), 2 * M_PI));
      if (err > 1e-9) ++failures;
      ++answered;
    }
  };
  std::vector<std::thread> readers;
  for (int k = 0; k < 3; ++k) readers.emplace_back(reader, k, k == 2 ? "recursive" : "global");
  std::mt19937 rng(99);
  Pose2 last = syn.truth.back();
  int added = 0;
  auto net = syn.network;  // (the same ATs, for a second solve at the end)
  for (int k = 0; k < 40; ++k) {
    const std::string from = std::to_string(59 + k), to = std::to_string(60 + k);
    const Pose2 step(0.5, 0.0, 0.05 * ((k % 5) - 2));
    const AT2 motion{step, cov3(0.02, 0.02, 0.01, 0.0)};
    ASSERT_EQ(svc->handle(post("/maps/walk/ats", at_json("", from, to, motion))).status, 200);
    ASSERT_TRUE(net.add_at("m" + to, net.frame_id(from), net.frame_id(to), motion));
    const Pose2 next = atnet::compose(last, step);
    syn.truth.push_back(next);
    last = next;
    const int back = static_cast<int>(rng() % 50);
    const AT2 closure{atnet::between(next, syn.truth[back]), cov3(0.05, 0.05, 0.02, 0.0)};
    const Reply r = svc->handle(post("/maps/walk/ats", at_json("", to, std::to_string(back), closure)));
    ASSERT_EQ(r.status, 200) << r.body;
    if (json::parse(r.body)["applied"] == true)
      ASSERT_TRUE(net.add_at("c" + to, net.frame_id(to), back, closure));
    added += 2;
    // (readers answer between additions: the replies interleave with the writes)
    for (const int seen = answered; answered < seen + 3 && failures == 0;) std::this_thread::yield();
  }
  done = true;
  for (auto& t : readers) t.join();
  EXPECT_EQ(failures, 0);
  EXPECT_GE(answered, 120);
  EXPECT_EQ(body_of(svc->handle(get("/maps/walk")))["frames"], 100);
  // and the answers followed the additions: the last is the batch optimum of all of them
  expect_at(body_of(svc->handle(get("/maps/walk/relative", {{"from", "0"}, {"to", "99"}}))),
            second_solve(net, 0, *net.find_frame("99")), 1e-7, "after the additions");
}

TEST(MapService, ReadersSeeOneConsistentMapWhileAWriterAdds) { readers_see_one_consistent_map(false); }
TEST(MapService, ReadersSeeOneConsistentMapWhileTheRecursiveMapIsRebuiltAside) {
  readers_see_one_consistent_map(true);
}

}  // namespace
