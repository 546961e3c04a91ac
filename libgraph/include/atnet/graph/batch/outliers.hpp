/// @file
/// @brief False ATs (wrong loop closures): found, named, and the network solved without them.
///
/// A front-end that mistakes one corridor for another adds an AT that no pose of the frames can
/// satisfy; least squares bends the whole map to it. The robust solve here minimises the
/// truncated least-squares cost Σ min(χ²_k, c²), with c² the χ² quantile of each AT's dimension
/// at a set probability, by graduated non-convexity (GNC: Yang, Antonante, Tzoumas and Carlone,
/// RA-L 2020): a sequence of weighted least-squares solves whose weights move from all-ones
/// (the convex surrogate) to 0/1 (the truncated cost) as the surrogate's μ grows.
///
/// It runs on the estimator's own systems, in three stages: GNC on the chordal relaxation of the
/// rotations, GNC on the translations given those rotations (both linear: one solve a step), then
/// GNC on the full problem (one Gauss-Newton step per μ). Each stage's verdicts are settled: the
/// ATs kept are solved the ordinary way and re-judged at that optimum until the set no longer
/// changes (an AT whose χ² there is within c² comes back; one past it goes), and the lower
/// truncated cost wins; a local search then tries bringing back the rejected ATs nearest the
/// threshold together, and taking out the kept ATs that the prediction of all the others
/// rejects (their leave-one-out χ²). So no start is bent by the false ATs, and the answer is the
/// ordinary solve of the network without them. ATs between consecutive frames (odometry) are
/// trusted by default: never rejected, and they hold the map together while the loop closures
/// are judged.
#pragma once

#include <string>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

struct OutlierOptions {
  /// An AT is false when its χ² at the solution exceeds the χ² quantile of this probability with
  /// the AT's dimension (3 in 2-D, 6 in 3-D) as degrees of freedom.
  double probability = 0.99;
  /// A kept AT is tested against the prediction of all the others (its leave-one-out χ²: how
  /// much the χ² falls without it) and taken out, if the truncated cost is then lower, when that
  /// exceeds the χ² quantile of this probability: it catches a false closure that bent the map
  /// until every AT fits within the threshold (FR079 with 10% random false closures, one draw:
  /// two kept, the truncated cost 3× the clean optimum's, 3.4 m rms off; with the test, all
  /// named). Stricter than `probability`, whose 1% of real ATs past it would each be a marginal
  /// decision moving the map (a 3-D Manhattan world: one real closure taken out for a cost 0.06
  /// lower moved the map 0.17 m rms); equal to it (or below: never looser), the test is the
  /// truncated cost's own for taking one AT out.
  double gate_probability = 0.999;
  /// ATs between consecutive frames (odometry, is_odometry()) are known inliers.
  bool trust_odometry = true;
  /// GNC's growth of μ per step ... (the paper's is 1.4; 2 was measured better here: with the
  /// settling after each stage, on M3500, intel and FR079 with 10–50% random, local and grouped
  /// false closures it named as many or more in every case, all of them at 50% random on M3500
  /// and intel where 1.4 kept 3 and 1, and took less time in 17 of the 18 cases)
  double mu_factor = 2.0;
  /// ... for at most this many steps per stage.
  int max_steps = 200;
  /// At most this many nonlinear solves of the kept ATs (each followed by a re-judgement).
  int max_rounds = 10;
  /// Each of those solves stops after this many iterations (at most the solve's own limit) unless
  /// its re-judgement keeps the same ATs: Gauss-Newton from a start bent by false ATs still kept
  /// can wander for its whole limit (M3500 with 10% random false closures: three rounds of 100
  /// iterations, 0.7 s of the search's 1 s) while the verdicts would change after a few.
  int round_iterations = 10;
  /// Scale the threshold by the noise the loop closures show (their median χ² over the χ²
  /// distribution's median: robust while fewer than half are false), for logs whose
  /// covariances are far from their residuals: the
  /// file's covariances overstated by a factor k let false ATs within √k of their standard
  /// deviations through. Off: the file's covariances as they are. Measured on intel, FR079 and
  /// M3500: every local false closure named, but 7–20% of the real ones rejected too (their
  /// residuals are heavier-tailed than the stated covariances' shape): not a default.
  bool scale_from_data = false;
};

/// A rejected AT: its id in the network given, its χ² at the solution of the network without the
/// rejected ATs, and the threshold it exceeds.
struct Outlier {
  AtId at = -1;
  double chi2 = 0.0;
  double threshold = 0.0;
};

template <class Pose>
struct RobustEstimate {
  /// The network without the rejected ATs: the same frames (ids and names) with the solution's
  /// poses as their initial estimates, the kept ATs in their order.
  Network<Pose> inliers;
  /// inliers.at(k) is the given network's AT kept[k].
  std::vector<AtId> kept;
  /// In the order of the network's ATs.
  std::vector<Outlier> outliers;
  /// The ordinary solve of `inliers` (the caller's options), poses per frame.
  Estimate<Pose> estimate;
  double threshold = 0.0;     ///< c² for one AT (its dimension's quantile, × noise_scale)
  double noise_scale = 1.0;   ///< scale_from_data: the scale found (1 otherwise)
  int trusted = 0;            ///< ATs taken as known inliers (odometry)
  int gnc_steps = 0;          ///< weighted solves of the three GNC stages (of the last search)
  int rounds = 0;             ///< ordinary solves of kept sets (of the last search)
  bool settled = true;        ///< false: the kept set still changed at max_rounds
  /// Said when an option could not be followed (e.g. too few loop closures for the noise's
  /// scale: the file's covariances were used); empty otherwise.
  std::string note;
};

/// True for an AT between frames adjacent in the network's order (ids differing by one: the
/// odometry of a log whose frames are numbered along the trajectory).
template <class Pose>
bool is_odometry(const Network<Pose>& network, AtId at);

/// The robust solve. `options` are the ordinary solve's (its start, algorithm, gauge; a robust
/// loss is not used: the truncation replaces it). The answer is the ordinary solve of the ATs
/// kept, from the search's poses (with the auto start, the chordal start of the ATs kept where its
/// χ² is lower): re-solving `inliers` gives it again. Errors: those of estimate(), a probability
/// outside (0, 1), a growth of μ not above 1, no step or round allowed, and a network whose ATs
/// have no angular error or a singular covariance (their χ² cannot be judged).
template <class Pose>
Expected<RobustEstimate<Pose>> estimate_without_outliers(const Network<Pose>& network,
                                                         const EstimateOptions& options = {},
                                                         const OutlierOptions& outliers = {});

/// The network with only the ATs marked in `keep` (same frames, ids and names; their initial
/// poses replaced by `poses` when given).
template <class Pose>
Network<Pose> subnetwork(const Network<Pose>& network, const std::vector<char>& keep,
                         const std::vector<Pose>* poses = nullptr);

}  // namespace atnet::graph
