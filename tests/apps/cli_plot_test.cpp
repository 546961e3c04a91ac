// atnet plot: the picture says what it draws, its ellipses stay on the page, and their sizes,
// shapes and colours are the query's answers.
#include <regex>

#include "cli_support.hpp"

namespace {

struct Drawn {
  double cx, cy, rx, ry, rotate;
  std::string stroke;
};

std::vector<Drawn> ellipses(const std::string& svg) {
  static const std::regex re(
      R"re(<ellipse cx="([-0-9.]+)" cy="([-0-9.]+)" rx="([-0-9.]+)" ry="([-0-9.]+)" transform="rotate\(([-0-9.]+) [^"]*\)" fill="none" stroke="([^"]+)")re");
  std::vector<Drawn> out;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), re); it != std::sregex_iterator(); ++it) {
    const auto& m = *it;
    out.push_back({std::stod(m[1]), std::stod(m[2]), std::stod(m[3]), std::stod(m[4]), std::stod(m[5]), m[6]});
  }
  return out;
}

double attribute(const std::string& svg, const char* name) {
  const std::regex re(std::string(name) + R"re(="([0-9.]+)")re");
  std::smatch m;
  EXPECT_TRUE(std::regex_search(svg, m, re)) << name;
  return std::stod(m[1]);
}

TEST(CliPlot, TheTitleNamesTheFileAndTheEllipsesStayOnThePage) {
  const std::string file = kData + "/manhattan400.g2o";
  const auto r = atnet("plot " + file);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find(">manhattan400.g2o: 400 frames"), std::string::npos);
  EXPECT_EQ(r.out.find(kData), std::string::npos) << "the title printed the file's path";
  const double width = attribute(r.out, "width"), height = attribute(r.out, "height");
  const auto drawn = ellipses(r.out);
  ASSERT_GE(drawn.size(), 5u);
  ASSERT_LE(drawn.size(), 70u);
  double largest = 0.0;
  for (const auto& e : drawn) {
    largest = std::max(largest, e.rx);
    EXPECT_GE(e.cx - e.rx, 0.0);
    EXPECT_LE(e.cx + e.rx, width);
    EXPECT_GE(e.cy - e.rx, 0.0);
    EXPECT_LE(e.cy + e.rx, height);
  }
  EXPECT_LE(largest, (width - 80.0) / 20.0 + 0.01) << "the largest spans at most a twentieth";
  // the scale bar's colours run from the first (0) to the last (the largest uncertainty)
  EXPECT_NE(r.out.find("#2c7bb6"), std::string::npos);
  EXPECT_NE(r.out.find("#d7191c"), std::string::npos);
}

TEST(CliPlot, EllipsesRelativeToAFrameAreTheQuerysAnswers) {
  // The Wheatstone bridge, every frame relative to w, at true size: each drawn ellipse's axes in
  // the proportions of `atnet query FILE w F` (the page's scale cancels), its rotation the query
  // ellipse's angle (w is at the origin, heading 0; the page's y points down).
  const std::string file = kData + "/fig3.atn";
  const auto r = atnet("plot " + file + " --relative-to w --ellipse-scale 1");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("relative to frame w"), std::string::npos);
  const auto drawn = ellipses(r.out);
  const std::vector<std::string> frames = {"t", "v", "u"};  // (w's own ellipse is a point)
  ASSERT_EQ(drawn.size(), frames.size());
  std::vector<JsonValue> q;
  for (const auto& f : frames) {
    const auto a = atnet("query " + file + " w " + f + " --json");
    ASSERT_EQ(a.code, 0) << a.err;
    q.push_back(json(a));
  }
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const double major = q[k]["ellipse"]["half_major"].number, minor = q[k]["ellipse"]["half_minor"].number;
    EXPECT_NEAR(drawn[k].ry / drawn[k].rx, minor / major, 2e-3) << frames[k];
    EXPECT_NEAR(drawn[k].rx / drawn[0].rx, major / q[0]["ellipse"]["half_major"].number, 2e-3) << frames[k];
    const double angle = -q[k]["ellipse"]["angle"].number * 180.0 / M_PI;
    EXPECT_NEAR(std::remainder(drawn[k].rotate - angle, 180.0), 0.0, 0.02) << frames[k];
  }
  // Most uncertain relative to w: the last colour of the scale.
  std::size_t most = 0;
  for (std::size_t k = 1; k < frames.size(); ++k)
    if (q[k]["ellipse"]["half_major"].number > q[most]["ellipse"]["half_major"].number) most = k;
  EXPECT_EQ(drawn[most].stroke, "#d7191c");
  // Twice the scale, twice the size.
  const auto twice = ellipses(atnet("plot " + file + " --relative-to w --ellipse-scale 2").out);
  ASSERT_EQ(twice.size(), drawn.size());
  for (std::size_t k = 0; k < drawn.size(); ++k) EXPECT_NEAR(twice[k].rx, 2 * drawn[k].rx, 0.011);
}

TEST(CliPlot, BadOptionsAreUsageErrors) {
  const std::string file = kData + "/fig3.atn";
  auto r = atnet("plot " + file + " --relative-to nowhere");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("fig3.atn"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("nowhere"), std::string::npos) << r.err;
  r = atnet("plot " + file + " --ellipse-scale -1");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("--ellipse-scale"), std::string::npos) << r.err;
}

}  // namespace
