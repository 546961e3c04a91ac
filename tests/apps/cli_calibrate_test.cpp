// atnet calibrate against closed forms.
#include "cli_support.hpp"

namespace {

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

}  // namespace
