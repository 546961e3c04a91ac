// One file solved as `atnet solve` solves it (atnet/tasks/solve_file.hpp), against the reader
// and the estimator called directly, and its report read back by the tests' own JSON reader.
#include "atnet/tasks/solve_file.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "atnet/io/network_io.hpp"
#include "support/json.hpp"

namespace atnet::tasks {
namespace {

namespace fs = std::filesystem;
const std::string kLog = std::string(ATNET_DATA_DIR) + "/manhattan400.g2o";

struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("atnet_tasks_" + std::to_string(::getpid()) + "_" +
                                        std::to_string(reinterpret_cast<std::uintptr_t>(this)));
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(SolveFile, IsTheReaderAndTheEstimatorAndItsReportSaysSo) {
  const Outcome o = solve_file(kLog, {});
  ASSERT_TRUE(o.ok) << o.error;
  auto read = io::read_network<Pose2>(kLog);
  ASSERT_TRUE(read);
  auto e = graph::estimate(read->network);
  ASSERT_TRUE(e);
  EXPECT_EQ(o.frames, read->network.frame_count());
  EXPECT_EQ(o.ats, read->network.at_count());
  EXPECT_EQ(o.iterations, e->iterations);
  EXPECT_EQ(o.chi2_final, e->chi2_final);
  EXPECT_EQ(o.converged, e->converged());
  EXPECT_TRUE(o.notes.empty());
  test::JsonValue j;
  std::string error;
  ASSERT_TRUE(test::parse_json(json_of(o), j, error)) << error;
  EXPECT_EQ(j["file"].string, kLog);
  EXPECT_EQ(j["chi2_final"].number, e->chi2_final);
  EXPECT_EQ(j["stop_reason"].string, o.reason);
  EXPECT_FALSE(j.has("outliers"));
  EXPECT_FALSE(j.has("marginals"));
}

TEST(SolveFile, WritesTheSolvedNetworkAndKeepsWhatExists) {
  TempDir t;
  SolveFileOptions fo;
  fo.out_dir = t.path.string();
  const Outcome o = solve_file(kLog, fo);
  ASSERT_TRUE(o.ok) << o.error;
  const fs::path written = t.path / "manhattan400.g2o";
  // The written network starts at the optimum: its χ² at the start is the solve's.
  auto again = io::read_network<Pose2>(written.string());
  ASSERT_TRUE(again);
  EXPECT_NEAR(graph::chi2(again->network, [&] {
                std::vector<Pose2> p;
                for (const auto& f : again->network.frames()) p.push_back(f.initial.value());
                return p;
              }()),
              o.chi2_final, 1e-6 * o.chi2_final);
  test::JsonValue j;
  std::string error;
  ASSERT_TRUE(test::parse_json(slurp(written.string() + ".json"), j, error)) << error;
  EXPECT_EQ(j["chi2_final"].number, o.chi2_final);

  const Outcome kept = solve_file(kLog, fo);  // exists: refused, a usage error
  EXPECT_FALSE(kept.ok);
  EXPECT_TRUE(kept.input_error);
  EXPECT_NE(kept.error.find("the force option replaces it"), std::string::npos) << kept.error;
  fo.force = true;
  EXPECT_TRUE(solve_file(kLog, fo).ok);

  // The input's own folder: never overwritten, even with force.
  SolveFileOptions same = fo;
  same.out_dir = fs::path(written).parent_path().string();
  const Outcome self = solve_file(written.string(), same);
  EXPECT_FALSE(self.ok);
  EXPECT_TRUE(self.input_error);
  EXPECT_NE(self.error.find("is the input file"), std::string::npos) << self.error;
}

TEST(SolveFile, SaysTheReadersNotesAndNamesAMissingFile) {
  TempDir t;
  const fs::path log = t.path / "tagged.g2o";
  {
    std::ofstream out(log);
    out << slurp(kLog) << "FROB 1 2 3\nFROB 4\n";
  }
  const Outcome o = solve_file(log.string(), {});
  ASSERT_TRUE(o.ok) << o.error;
  ASSERT_EQ(o.notes.size(), 1u);
  EXPECT_EQ(o.notes[0], log.string() + ": skipped 2 records with unknown tags");

  const Outcome missing = solve_file((t.path / "none.g2o").string(), {});
  EXPECT_FALSE(missing.ok);
  EXPECT_TRUE(missing.input_error);
  EXPECT_NE(missing.error.find("none.g2o"), std::string::npos) << missing.error;

  SolveFileOptions fo;
  fo.solve.reference = "nope";
  const Outcome ref = solve_file(kLog, fo);
  EXPECT_FALSE(ref.ok);
  EXPECT_TRUE(ref.input_error);
  EXPECT_EQ(ref.error, kLog + ": no frame named 'nope' (reference)");
}

TEST(SolveFile, CalibrationAndOutliersAreReportedAsAsked) {
  SolveFileOptions fo;
  fo.solve.calibrate = true;
  fo.solve.outliers = true;
  fo.covariances = true;
  const Outcome o = solve_file(kLog, fo);
  ASSERT_TRUE(o.ok) << o.error;
  ASSERT_EQ(o.notes.size(), 1u);
  EXPECT_EQ(o.notes[0].rfind(kLog + ": calibrated: odometry x", 0), 0u) << o.notes[0];
  ASSERT_TRUE(o.outliers);
  test::JsonValue j;
  std::string error;
  ASSERT_TRUE(test::parse_json(json_of(o), j, error)) << error;
  ASSERT_TRUE(j.has("outliers"));
  EXPECT_EQ(j["outliers"].array.size(), o.outliers->rejected.size());
  ASSERT_TRUE(j.has("marginals"));
  EXPECT_EQ(static_cast<int>(j["marginals"].array.size()), o.frames);
}

}  // namespace
}  // namespace atnet::tasks
