// The command line as a whole: help and usage, bad input naming file and line (the corpus of
// tests/corpus/bad), interrupted batches, --degrees, the warnings, simulate.
#include "cli_support.hpp"

namespace {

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

}  // namespace
