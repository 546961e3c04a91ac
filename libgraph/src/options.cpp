#include "atnet/graph/options.hpp"

#include <cmath>
#include <cstdlib>

namespace atnet::graph {

namespace {

template <class E, std::size_t N>
std::span<const Word<E>> of(const Word<E> (&table)[N]) {
  return {table, N};
}

}  // namespace

std::span<const Word<Initialisation>> words(Initialisation) {
  static const Word<Initialisation> w[] = {{Initialisation::kAuto, "auto"},
                                           {Initialisation::kFile, "file"},
                                           {Initialisation::kSpanningTree, "tree"},
                                           {Initialisation::kChordal, "chordal"},
                                           {Initialisation::kCertified, "certified"}};
  return of(w);
}

std::span<const Word<Algorithm>> words(Algorithm) {
  static const Word<Algorithm> w[] = {{Algorithm::kGaussNewton, "gn"},
                                      {Algorithm::kLevenbergMarquardt, "lm"}};
  return of(w);
}

std::span<const Word<RobustLoss>> words(RobustLoss) {
  static const Word<RobustLoss> w[] = {
      {RobustLoss::kHuber, "huber"}, {RobustLoss::kCauchy, "cauchy"}, {RobustLoss::kNone, "none"}};
  return of(w);
}

std::span<const Word<StopReason>> words(StopReason) {
  static const Word<StopReason> w[] = {{StopReason::kConverged, "converged"},
                                       {StopReason::kIterationLimit, "iteration limit"},
                                       {StopReason::kLinear, "linear (solved exactly)"}};
  return of(w);
}

std::span<const Word<Backend>> words(Backend) {
  static const Word<Backend> w[] = {{Backend::kNative, "native"}, {Backend::kCeres, "ceres"}};
  return of(w);
}

std::span<const Word<QueryMethod>> words(QueryMethod) {
  static const Word<QueryMethod> w[] = {{QueryMethod::kGlobal, "global"},
                                        {QueryMethod::kReduce, "reduce"},
                                        {QueryMethod::kRecursive, "recursive"},
                                        {QueryMethod::kUnscented, "unscented"}};
  return of(w);
}

std::span<const Word<McAnswer>> words(McAnswer) {
  static const Word<McAnswer> w[] = {{McAnswer::kGlobal, "global"}, {McAnswer::kReduce, "reduce"}};
  return of(w);
}

std::span<const Word<ChainMethod>> words(ChainMethod) {
  static const Word<ChainMethod> w[] = {{ChainMethod::kFirstOrder, "first-order"},
                                        {ChainMethod::kUnscented, "unscented"}};
  return of(w);
}

std::span<const Word<ReduceStrategy>> words(ReduceStrategy) {
  static const Word<ReduceStrategy> w[] = {{ReduceStrategy::kAuto, "auto"},
                                           {ReduceStrategy::kDeltaY, "delta-y"},
                                           {ReduceStrategy::kDelete, "delete"}};
  return of(w);
}

std::span<const Word<ReductionKind>> words(ReductionKind) {
  static const Word<ReductionKind> w[] = {{ReductionKind::kSeriesParallel, "series-parallel"},
                                          {ReductionKind::kDeltaY, "delta-y"},
                                          {ReductionKind::kDeletion, "deletion"}};
  return of(w);
}

std::span<const Word<DeltaYMeans>> words(DeltaYMeans) {
  static const Word<DeltaYMeans> w[] = {{DeltaYMeans::kMerged, "merged"},
                                        {DeltaYMeans::kConsistent, "consistent"}};
  return of(w);
}

std::span<const Word<OutlierNoise>> words(OutlierNoise) {
  static const Word<OutlierNoise> w[] = {{OutlierNoise::kFile, "file"}, {OutlierNoise::kData, "data"}};
  return of(w);
}

std::span<const Word<FalseClosureKind>> words(FalseClosureKind) {
  static const Word<FalseClosureKind> w[] = {{FalseClosureKind::kRandom, "random"},
                                             {FalseClosureKind::kLocal, "local"},
                                             {FalseClosureKind::kGrouped, "grouped"}};
  return of(w);
}

std::span<const Word<StepKind>> words(StepKind) {
  static const Word<StepKind> w[] = {{StepKind::kMotion, "motion"},
                                     {StepKind::kMeasurement, "measurement"},
                                     {StepKind::kRejected, "rejected"}};
  return of(w);
}

Expected<double> parse_number_option(std::string_view name, const std::string& text) {
  char* end = nullptr;
  const double d = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(d)) {
    return Error{"option " + std::string(name) + ": '" + text + "' is not a number"};
  }
  return d;
}

}  // namespace atnet::graph
