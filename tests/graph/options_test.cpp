// Each option's words (graph/options.hpp): every value's word reads back as that value, words are
// distinct within an option, messages list them in order, and a subset restricts what is read.
// The words themselves are the interface scripts rely on: they are checked against the ones the
// command line's help and the JSON reports use (spelled out here, not taken from the table).
#include "atnet/graph/options.hpp"

#include <gtest/gtest.h>

#include <set>

#include "atnet/io/network_io.hpp"

namespace atnet::graph {
namespace {

template <class E>
void round_trips(const std::vector<std::string>& expected) {
  std::vector<std::string> got;
  std::set<std::string> distinct;
  for (const auto& w : words(E{})) {
    got.push_back(w.text);
    distinct.insert(w.text);
    EXPECT_EQ(word(w.value), w.text);
    auto back = parse_option<E>("x", w.text);
    ASSERT_TRUE(back.ok()) << w.text;
    EXPECT_EQ(*back, w.value) << w.text;
  }
  EXPECT_EQ(got, expected);
  EXPECT_EQ(distinct.size(), got.size());
  EXPECT_FALSE(parse_option<E>("x", "").ok());
  EXPECT_FALSE(parse_option<E>("x", got.front() + " ").ok()) << "no trimming: words are exact";
}

TEST(Options, EveryWordReadsBackAsItsValue) {
  round_trips<Initialisation>({"auto", "file", "tree", "chordal", "certified"});
  round_trips<Algorithm>({"gn", "lm"});
  round_trips<RobustLoss>({"huber", "cauchy", "none"});
  round_trips<StopReason>({"converged", "iteration limit", "linear (solved exactly)"});
  round_trips<Backend>({"native", "ceres"});
  round_trips<QueryMethod>({"global", "reduce", "recursive", "unscented"});
  round_trips<McAnswer>({"global", "reduce"});
  round_trips<ChainMethod>({"first-order", "unscented"});
  round_trips<ReduceStrategy>({"auto", "delta-y", "delete"});
  round_trips<ReductionKind>({"series-parallel", "delta-y", "deletion"});
  round_trips<DeltaYMeans>({"merged", "consistent"});
  round_trips<OutlierNoise>({"file", "data"});
  round_trips<FalseClosureKind>({"random", "local", "grouped"});
  round_trips<StepKind>({"motion", "measurement", "rejected"});
  round_trips<io::Format>({"native", "g2o", "toro"});
}

TEST(Options, MessagesNameTheOptionAsTheCallerSpellsItAndListTheWords) {
  auto bad = parse_option<Initialisation>("--init", "sideways");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().message, "--init must be auto, file, tree, chordal or certified");
  EXPECT_EQ(parse_option<Algorithm>("algorithm", "newton").error().message, "algorithm must be gn or lm");
  EXPECT_EQ(choices<RobustLoss>(), "huber, cauchy or none");
  EXPECT_EQ(choices<ChainMethod>(), "first-order or unscented");
  // A subset: only those words are read, and only those are listed.
  const auto only = {QueryMethod::kGlobal, QueryMethod::kReduce};
  EXPECT_EQ(*parse_option<QueryMethod>("--method", "reduce", only), QueryMethod::kReduce);
  auto outside = parse_option<QueryMethod>("--method", "recursive", only);
  ASSERT_FALSE(outside.ok());
  EXPECT_EQ(outside.error().message, "--method must be global or reduce");
  EXPECT_EQ(choices<QueryMethod>({QueryMethod::kUnscented}), "unscented");
  EXPECT_EQ(word(static_cast<Algorithm>(7)), "?");
}

}  // namespace
}  // namespace atnet::graph
