/// @file
/// @brief Each enumerated option's words, written once: the text a user types or reads for a
/// value (the command line's `--init chordal`, Python's `init="chordal"`, the JSON reports'
/// `"stop_reason": "converged"`) and back.
///
///     parse_option<Initialisation>("--init", "chordal")  → Initialisation::kChordal
///     parse_option<Initialisation>("init", "sideways")   → Error "init must be auto, file, tree or chordal"
///     word(StopReason::kConverged)                       → "converged"
///
/// A caller names the option as its own interface spells it ("--init", "init"); the words are
/// the same everywhere. `words(E{})` lists an enumeration's words in the order messages give them
/// (found by argument-dependent lookup, so io::Format's live beside it in the io library).
#pragma once

#include <initializer_list>
#include <span>
#include <string>
#include <string_view>

#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/uncertainty/network_monte_carlo.hpp"
#include "atnet/graph/recursive/recursive.hpp"
#include "atnet/graph/reduce/reduce.hpp"
#include "atnet/graph/network/simulate.hpp"

namespace atnet::graph {

/// One value of an enumerated option and its word.
template <class E>
struct Word {
  E value;
  const char* text;
};

/// Which estimator solves a batch problem: the library's own, or the Ceres backend (a separate
/// library, atnet::graph_ceres, where atnet was built with Ceres).
enum class Backend { kNative, kCeres };
/// How a query answers the AT between two frames: the batch estimator's marginals, the
/// series-parallel reducer, the recursive estimator after the whole log, or the unscented
/// transform along the chain that joins them.
enum class QueryMethod { kGlobal, kReduce, kRecursive, kUnscented };
/// How a chain of ATs is compounded: first order (Eqs. 3–5) or by the unscented transform.
enum class ChainMethod { kFirstOrder, kUnscented };
/// The Delta-Y transform's means: the one-pass merged sides, or the triangle's consistent ones.
enum class DeltaYMeans { kMerged, kConsistent };
/// The outlier search's thresholds: from the file's noise model, or scaled by the data's.
enum class OutlierNoise { kFile, kData };

std::span<const Word<Initialisation>> words(Initialisation);  // auto file tree chordal
std::span<const Word<Algorithm>> words(Algorithm);            // gn lm
std::span<const Word<RobustLoss>> words(RobustLoss);          // huber cauchy none
std::span<const Word<StopReason>> words(StopReason);
std::span<const Word<Backend>> words(Backend);                // native ceres
std::span<const Word<QueryMethod>> words(QueryMethod);        // global reduce recursive unscented
std::span<const Word<McAnswer>> words(McAnswer);              // global reduce
std::span<const Word<ChainMethod>> words(ChainMethod);        // first-order unscented
std::span<const Word<ReduceStrategy>> words(ReduceStrategy);  // auto delta-y delete
std::span<const Word<ReductionKind>> words(ReductionKind);    // series-parallel delta-y deletion
std::span<const Word<DeltaYMeans>> words(DeltaYMeans);        // merged consistent
std::span<const Word<OutlierNoise>> words(OutlierNoise);      // file data
std::span<const Word<FalseClosureKind>> words(FalseClosureKind);  // random local grouped
std::span<const Word<StepKind>> words(StepKind);              // motion measurement rejected

/// The word of a value ("?" for a value outside the enumeration).
template <class E>
std::string word(E value) {
  for (const auto& w : words(E{}))
    if (w.value == value) return w.text;
  return "?";
}

/// "a, b or c": the words of E, or of the values `only`, for messages.
template <class E>
std::string choices(std::initializer_list<E> only = {}) {
  std::string out;
  const auto all = words(E{});
  const std::size_t n = only.size() ? only.size() : all.size();
  std::size_t k = 0;
  auto add = [&](const char* text) {
    out += (k == 0 ? "" : k + 1 == n ? " or " : ", ");
    out += text;
    ++k;
  };
  if (only.size() == 0) {
    for (const auto& w : all) add(w.text);
  } else {
    for (E v : only) add(word(v).c_str());
  }
  return out;
}

/// The value whose word is `text`, restricted to `only` when given; otherwise an Error
/// "NAME must be a, b or c", NAME as the caller's interface spells the option.
template <class E>
Expected<E> parse_option(std::string_view name, std::string_view text,
                         std::initializer_list<E> only = {}) {
  for (const auto& w : words(E{})) {
    if (text != w.text) continue;
    bool allowed = only.size() == 0;
    for (E v : only) allowed = allowed || v == w.value;
    if (allowed) return w.value;
  }
  return Error{std::string(name) + " must be " + choices<E>(only)};
}

/// The finite number that is all of `text`, or the Error "option NAME: 'text' is not a number",
/// NAME as the caller's interface spells the option.
Expected<double> parse_number_option(std::string_view name, const std::string& text);

}  // namespace atnet::graph
