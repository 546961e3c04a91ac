// atnet certify and atnet solve --certify: the library's certificate reaches the command line,
// a local minimum is refused with the warning, bad input is named.
#include "atnet/graph/batch/certify.hpp"
#include "cli_support.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

// A ring of 16 frames whose file poses wind once more than the truth: from the file's start the
// solve stays in that local minimum; the chordal start reaches the global one.
std::string wound_ring(const fs::path& dir) {
  atnet::graph::Network2 net;
  const int n = 16;
  std::vector<atnet::Pose2> truth;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n;
    truth.emplace_back(3 * std::cos(a), 3 * std::sin(a), a + kPi / 2);
    net.add_frame(std::to_string(i), atnet::Pose2(truth[i].x, truth[i].y, truth[i].theta() + a)).value();
  }
  Eigen::Matrix3d cov = Eigen::Vector3d(0.05, 0.05, 5e-5).asDiagonal();
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    const atnet::Pose2 z = between(truth[i], truth[j]);
    net.add_at("", i, j, {atnet::Pose2(z.x + 0.01 * std::sin(3.0 * i), z.y, z.theta() + 0.002 * std::cos(i)), cov}).value();
  }
  const std::string path = (dir / "wound.g2o").string();
  std::ofstream(path) << atnet::io::write_network(net, atnet::io::Format::kG2o).value();
  return path;
}

TEST(Cli, CertifyReportsTheLibrarysCertificate) {
  const std::string file = kData + "/manhattan400.g2o";
  const Outcome r = atnet("certify " + file + " --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const JsonValue j = json(r);
  auto loaded = atnet::io::read_network(file);
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(loaded.value()).network;
  auto e = atnet::graph::estimate(net);
  ASSERT_TRUE(e.ok());
  auto c = atnet::graph::certify(net, e->poses, e->reference.front());
  ASSERT_TRUE(c.ok()) << c.error().message;
  EXPECT_TRUE(j["certified"].boolean);
  EXPECT_EQ(j["certified"].boolean, c->certified);
  EXPECT_NEAR(j["isotropic_cost"].number, c->isotropic_cost, 1e-9 * c->isotropic_cost);
  EXPECT_NEAR(j["suboptimality_bound"].number, c->suboptimality_bound, 1e-6 * c->suboptimality_bound);
  EXPECT_NEAR(j["tolerance"].number, c->tolerance, 1e-12 * c->tolerance);
  EXPECT_GE(j["lambda_min"].number, -j["tolerance"].number);
  EXPECT_NEAR(j["chi2_final"].number, e->chi2_final, 1e-9 * e->chi2_final);
  EXPECT_GT(j["seconds"].number, 0.0);
  EXPECT_EQ(j["problem"].string, "isotropic");
  // The text line says it; solve --certify carries the same object under "certificate".
  const Outcome text = atnet("certify " + file);
  EXPECT_NE(text.out.find("certified global optimum of the isotropic problem"), std::string::npos) << text.out;
  const Outcome s = atnet("solve " + file + " --certify --json");
  ASSERT_EQ(s.code, 0) << s.err;
  EXPECT_TRUE(json(s)["certificate"]["certified"].boolean);
  EXPECT_NE(atnet("solve " + file + " --certify").out.find(", certified,"), std::string::npos);
}

TEST(Cli, ALocalMinimumIsNotCertifiedAndSaysSo) {
  TempDir t;
  const std::string file = wound_ring(t.path);
  const Outcome local = atnet("certify " + file + " --init file --json");
  EXPECT_EQ(local.code, 1) << local.err;
  const JsonValue j = json(local);
  EXPECT_FALSE(j["certified"].boolean);
  EXPECT_LT(j["lambda_min"].number, -j["tolerance"].number);
  EXPECT_GT(j["suboptimality_bound"].number, 0.0);
  const Outcome global = atnet("certify " + file + " --json");
  EXPECT_EQ(global.code, 0) << global.err;
  const JsonValue g = json(global);
  EXPECT_TRUE(g["certified"].boolean);
  // The bound covers the gap between the two.
  EXPECT_GE(j["suboptimality_bound"].number, j["isotropic_cost"].number - g["isotropic_cost"].number);
  EXPECT_GT(j["isotropic_cost"].number, g["isotropic_cost"].number);
  // solve --certify: the summary line and the warning.
  const Outcome s = atnet("solve " + file + " --init file --certify");
  EXPECT_EQ(s.code, 0) << s.err;
  EXPECT_NE(s.out.find(", not certified,"), std::string::npos) << s.out;
  EXPECT_NE(s.err.find("not certified: the answer may be a local minimum"), std::string::npos) << s.err;
}

// --isotropic: a log with an information matrix that is not positive definite (its blocks are)
// is refused as it is and solved through the isotropic problem, its answer certified; the
// written network re-solves to the same answer.
TEST(Cli, IsotropicSolvesWhatTheFullInformationCannot) {
  TempDir t;
  std::ifstream in(kData + "/manhattan400.g2o");
  std::ostringstream text;
  int edges = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("EDGE_SE2", 0) == 0 && ++edges == 50) {
      std::istringstream f(line);
      std::vector<std::string> tok;
      for (std::string w; f >> w;) tok.push_back(w);
      tok[8] = std::to_string(2.0 * std::sqrt(std::stod(tok[6]) * std::stod(tok[11])));  // x-θ coupling past sqrt(I_xx I_θθ)
      line.clear();
      for (const auto& w : tok) line += w + " ";
    }
    text << line << "\n";
  }
  const std::string file = (t.path / "coupled.g2o").string();
  std::ofstream(file) << text.str();
  const Outcome plain = atnet("solve " + file);
  EXPECT_EQ(plain.code, 2);
  EXPECT_NE(plain.err.find("not positive definite"), std::string::npos) << plain.err;
  const Outcome iso = atnet("solve " + file + " --isotropic --json --out " + (t.path / "o").string());
  ASSERT_EQ(iso.code, 0) << iso.err;
  const JsonValue j = json(iso);
  EXPECT_TRUE(j["certificate"]["certified"].boolean);
  EXPECT_NE(iso.err.find("isotropic: every AT's information reduced"), std::string::npos) << iso.err;
  // The answer written is the isotropic problem's optimum: certifying it moves nothing.
  auto written = atnet::io::read_network((t.path / "o" / "coupled.g2o").string());
  ASSERT_TRUE(written.ok());
  const auto& net = std::get<atnet::io::Loaded<atnet::Pose2>>(written.value()).network;
  std::vector<atnet::Pose2> poses;
  for (const auto& f : net.frames()) poses.push_back(f.initial.value());
  auto cert = atnet::graph::certify(net, poses);
  ASSERT_TRUE(cert.ok()) << cert.error().message;
  EXPECT_TRUE(cert->certified);
  EXPECT_LT(cert->rotation_change, 1e-6);
  EXPECT_NEAR(cert->isotropic_cost, j["certificate"]["isotropic_cost"].number,
              1e-8 * cert->isotropic_cost);
  const Outcome c = atnet("certify " + file + " --isotropic --json");
  ASSERT_EQ(c.code, 0) << c.err;
  EXPECT_TRUE(json(c)["certified"].boolean);
}

TEST(Cli, CertifyRefusesWhatItCannotDo) {
  const Outcome bad = atnet("certify " + kData + "/manhattan400.g2o --tolerance 2");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("--tolerance must be in (0, 1)"), std::string::npos) << bad.err;
  EXPECT_EQ(atnet("certify").code, 2);
  EXPECT_EQ(atnet("certify /no/such/file.g2o").code, 2);
  // A network without angular error: its solve is linear, nothing to certify (exit 1, said).
  TempDir t;
  const std::string exact = (t.path / "exact.atn").string();
  std::ofstream(exact) << "dimension 2\n"
                          "at A a b 1 0 0  cov 0.1 0 0 0.1 0 0\n"
                          "at B b c 1 0 0  cov 0.1 0 0 0.1 0 0\n"
                          "at C a c 2 0.1 0  cov 0.1 0 0 0.1 0 0\n";
  const Outcome e = atnet("certify " + exact);
  EXPECT_EQ(e.code, 1) << e.err;
  EXPECT_NE(e.err.find("no angular error"), std::string::npos) << e.err;
}

}  // namespace
