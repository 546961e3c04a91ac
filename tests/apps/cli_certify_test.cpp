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
