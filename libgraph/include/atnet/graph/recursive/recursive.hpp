/// @file
/// @brief The recursive form of the stacked-state estimator and the paper's sensing procedure
/// (Section 6.2).
///
/// ATs are processed one at a time, in log order. An AT that reaches a new frame (a motion)
/// extends the state; an AT between known frames (a sensing, a loop closure) is a measurement
/// update. The estimator keeps the information form: the sparse information matrix of the
/// stacked state, linearised at a point x₀, is held as a block Cholesky factor (one dense block
/// per frame) that each AT modifies in place — a new frame is a new last block, a measurement a
/// rank-d update along its path in the elimination tree — and the estimate is
/// x₀ ⊞ δ with H δ = −g. When some frame's δ exceeds a threshold the estimator re-linearises at
/// the estimate and refactors with a fresh fill-reducing order (and reorders when fill has grown).
/// No dense covariance of the map is ever formed; `relative(a, b)` recovers the joint marginal of
/// the two frames from the factor, as the batch marginals do.
///
/// A map without angular error (every AT's rotation exactly known, the paper's linear case) keeps
/// only the translations in the state: the rotations follow exactly by compounding and the
/// problem is linear, so after every step the estimate equals the batch estimator's on the ATs
/// seen so far.
///
/// The sensing procedure: `feasibility` (is the object inside a sensor's field of view at a
/// confidence, and with what probability: atnet/sensing.hpp), `sense` (merge several sensings of one
/// relation, gate the result against the prediction with a χ² test, update the map only if it
/// passes), `sense_polar` (a range-bearing sensing through the nonlinear measurement model), and
/// `plan` (the covariance a relation would have after a proposed sensing, from the joint marginal
/// of the frames involved, without changing the map).
#pragma once

#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/sensing.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

struct RecursiveOptions {
  /// Re-linearise when some frame's step from the linearisation point has a component larger
  /// than this (metres or radians). Then the frames whose step exceeds a tenth of it, and only
  /// those, move their linearisation point, and the part of the factor their terms reach is
  /// recomputed in its current order (iSAM2's fluid re-linearisation on one factor); where that
  /// part would cost more than half a refactorisation of the factor as it is, or the map is
  /// looked after aside (below), every frame moves and the factor is rebuilt in a fresh order.
  /// 0 re-linearises after every AT (the iterated filter).
  double relinearise_threshold = 0.1;
  /// At most this many re-linearisations (Gauss-Newton steps) in a row; further steps, if still
  /// needed, come at the next check (measured: 1 is as accurate online as 10 on M3500 and
  /// city10000, and 25–45% faster).
  int max_relinearisations = 1;
  /// ... and not before this many ATs since the last one (in between, the estimate is the
  /// Gauss-Newton step from the linearisation point), unless an AT moves its own frames past
  /// three times the threshold (a loop closure pulling the map: the step at the newest AT's
  /// frames is looked at after every AT, by a path solve). From then on that step is looked at
  /// after every AT and the whole map's step (a solve of the whole map) after every this-many
  /// ATs, or after every 25th AT while the last look found it past half the threshold.
  int relinearise_interval = 50;
  /// Reorder (refactor with a fresh AMD order) when the factor has grown to this multiple of
  /// its size after the last ordering.
  double reorder_fill_ratio = 2.5;
  /// Threads for the refactorisations (0: every core); the factor is bitwise the same for every
  /// count. With more than one, a large map's refactorisations are built aside (below).
  int threads = 0;
  /// A map whose factor has reached this size (below: in its last fresh order, or 1.25 times
  /// it as the factor grows) is looked after aside, on a second thread, while the steps go on with the current factor (#29): every relinearise_interval
  /// ATs a refactorisation in a fresh order is built there, its estimate looked at, and where
  /// some frame's step exceeds relinearise_threshold it is built again at the estimate (a
  /// re-linearisation); a factor grown by reorder_fill_ratio is reordered there. The ATs added
  /// meanwhile are handed over to it, and the first step after it holds them all adopts it
  /// (StepReport::adopted): no step solves or refactors the whole map. Which step adopts it
  /// depends on the threads' timing, so the online estimate of such a map can differ between
  /// runs in its last digits (the optimum relinearise() reaches does not), and a replay that
  /// runs faster than real time lags as many steps behind a re-linearisation as come during a
  /// build (refactor_aside_wait_ms). The size is that of the factor in its last fresh order (a
  /// factor refactored in the step in about 4 ms: M3500's is 190,000 at its end), or 1.25 times
  /// it as the factor has grown by updates since. Below it, with threads = 1, or with a
  /// negative value, the steps look and refactor themselves, as described above; a map that
  /// has reached it stays aside.
  double refactor_aside_nonzeros = 2.0e5;
  /// While a factor is being built aside, each step waits for it for at most this long
  /// (milliseconds): a replay faster than real time then lags fewer steps behind the
  /// re-linearisation it asked for, at the price of its speed (a robot's steps, further apart,
  /// never wait). Once it is built, a step waits for the worker to apply a few of the ATs that
  /// came meanwhile (for at most 0.25 ms), so that it catches up.
  double refactor_aside_wait_ms = 0.0;
  /// While a factor is being built aside, a step whose newest AT's frames have moved more than
  /// this multiple of relinearise_threshold from the linearisation point (once
  /// relinearise_interval ATs have passed since the last re-linearisation) drops the build and
  /// re-linearises itself: the build lags too far behind a map moving that fast. Measured with
  /// the logs in their files' order (every loop closure after all the odometry), replayed as
  /// fast as the steps go: torus3D's online χ² 1.5e8 and 23 s without it, 14,601 and 4.8 s with
  /// 10 (the steps refactoring themselves: 14,583, 5.4 s), 17,093 with 30; with 3, city10000 in
  /// frame order had a worst step of 42 ms (10: 4.3 ms). 0: never.
  double aside_step_limit = 10.0;
  /// replay(): the χ² gate's probability for the log's sensings (Section 6.2, step 2).
  double gate_probability = 0.99;
  /// replay(): every loop closure (an AT between two frames already in the map) passes the same
  /// gate when it arrives: the squared Mahalanobis distance of the AT from the map's prediction,
  /// with the two covariances summed, against the χ² quantile of gate_probability; a rejected
  /// one leaves the map unchanged and is reported (the online form of outliers.hpp).
  bool gate_loop_closures = false;
  /// ... except odometry (ATs between consecutive frames, is_odometry()), unless this is false.
  bool trust_odometry = true;
};

enum class StepKind {
  kMotion,       ///< a new frame entered the state
  kMeasurement,  ///< an update between known frames
  kRejected,     ///< a sensing failed its gate; the map is unchanged
};

/// A refactorisation built aside (RecursiveOptions::refactor_aside_nonzeros) that a step began by
/// adopting.
enum class AdoptedFactor { kNone, kReordered, kRelinearised };

struct StepReport {
  StepKind kind = StepKind::kMotion;
  FrameId frame = -1;        ///< the new frame (motions)
  int relinearisations = 0;  ///< how many times this step re-linearised (in the step)
  bool reordered = false;    ///< ... or refactored with a fresh order
  AdoptedFactor adopted = AdoptedFactor::kNone;  ///< began with a factor built aside
};

/// Counters over the estimator's life (for benchmarks and reports).
struct RecursiveStatistics {
  int motions = 0;
  int measurements = 0;
  int rejected = 0;
  int relinearisations = 0;
  /// ... of which moved only some frames and recomputed the part of the factor above their
  /// terms, in its order (RecursiveOptions::relinearise_threshold)
  int partial_relinearisations = 0;
  int reorders = 0;  ///< refactorisations with a fresh order (incl. re-linearisations)
  double factor_nonzeros = 0.0;
  // Where the time went (seconds): refactorisations (assembly, ordering, factorisation),
  // row additions and updates of the factor, and the solves for the estimate.
  double seconds_refactor = 0.0;
  double seconds_modify = 0.0;
  double seconds_solve = 0.0;
  /// ... and on the second thread: the refactorisations built aside, with the ATs handed over.
  double seconds_aside = 0.0;
  /// Builds aside dropped because the steps outran them (RecursiveOptions::aside_step_limit):
  /// the step re-linearised instead.
  int asides_dropped = 0;
};

/// A range-bearing sensing of frame `to`'s origin from frame `from`: 2-D (range, bearing), 3-D
/// (range, azimuth, elevation) as in atnet/polar.hpp, with its covariance in that order.
struct PolarSensing {
  Eigen::VectorXd z;
  Eigen::MatrixXd cov;
};

/// The outcome of a sensing (Section 6.2 steps 2 and 3).
template <class Pose>
struct SensingReport {
  /// Each sensing's own gate: its innovation against the prediction, with its covariance plus
  /// the prediction's. Only those that pass are merged.
  std::vector<GateResult> each;
  int merged = 0;               ///< how many sensings were merged into one (0: none passed)
  /// The merged ones against each other: Σ ν_kᵀ C_k⁻¹ ν_k of their differences from the merge,
  /// χ² with (merged − 1)·d degrees of freedom; always accepted for one. A failure rejects them
  /// all (which of them is wrong cannot be told).
  GateResult agreement;
  Eigen::VectorXd observation;  ///< merged: (x y θ), (x y z qx qy qz qw), or polar
  Eigen::MatrixXd observation_cov;
  Eigen::VectorXd predicted;       ///< the prediction from the map, in the same coordinates
  Eigen::MatrixXd innovation_cov;  ///< prediction covariance + observation covariance
  GateResult gate;                 ///< χ² test of the merged one's innovation (none passed: the first's own)
  bool applied = false;            ///< false: rejected as a glitch, map unchanged
  StepReport step;
};

/// Step 1 of Section 6.2: the predicted AT of the object in the sensor's frame and whether
/// sensing it is feasible.
template <class Pose>
struct FeasibilityReport {
  ApproxTransform<Pose> predicted;
  Feasibility feasibility;
};

/// A proposed sensing's effect on a relation, without changing the map.
template <class Pose>
struct Plan {
  ApproxTransform<Pose> before;  ///< relative(a, b) now
  ApproxTransform<Pose> after;   ///< its covariance after the proposed sensing (same mean)
  /// With a task region (a doorway, in a's frame; x-y in 3-D): P(b's position inside it) now
  /// and after the sensing. NaN without a region.
  double probability_before = std::numeric_limits<double>::quiet_NaN();
  double probability_after = std::numeric_limits<double>::quiet_NaN();
};

/// Not safe for concurrent use, not even of the const members (they share solve caches).
template <class Pose>
class RecursiveEstimator {
 public:
  using Covariance = typename Pose::Covariance;

  explicit RecursiveEstimator(RecursiveOptions options = {});
  RecursiveEstimator(RecursiveEstimator&&) noexcept;
  RecursiveEstimator& operator=(RecursiveEstimator&&) noexcept;
  ~RecursiveEstimator();

  /// Starts the map with its reference frame at `pose` (the gauge; its pose is fixed). Once.
  Expected<FrameId> start(const std::string& reference, const Pose& pose = Pose());

  /// One AT in log order: `from` or `to` may be a new frame (a motion), or both known (a
  /// measurement). Errors: both frames unknown, a self-loop, a bad covariance, an AT with angular
  /// error in a map without (or the reverse), a rotation that contradicts exactly known ones.
  /// These are found before anything changes; a numerical failure on the way (in the factor's
  /// modification, a re-linearisation or a reordering) puts the map back as it was before the
  /// AT and says so.
  Expected<StepReport> add(const std::string& name, const std::string& from, const std::string& to,
                           const ApproxTransform<Pose>& at,
                           const std::optional<FileNoise<Pose>>& noise = {});

  /// Section 6.2, step 1: the AT of `object` relative to `sensor` and the feasibility of sensing
  /// it with the field of view at `confidence` (atnet/sensing.hpp; in 3-D, the x-y top view).
  Expected<FeasibilityReport<Pose>> feasibility(FrameId sensor, FrameId object,
                                                const FieldOfView& fov, double confidence) const;

  /// Section 6.2, steps 2–3: gates each sensing of the relation from → to against the
  /// prediction relative(from, to) at `gate_probability` (χ² with as many degrees of freedom as
  /// the observation has), merges those that pass (Eqs. 8–10), gates the merged one again (they
  /// may disagree with each other), and updates the map only if it passes. A glitch beside good
  /// sensings is so rejected alone.
  Expected<SensingReport<Pose>> sense(FrameId from, FrameId to,
                                      std::span<const ApproxTransform<Pose>> sensings,
                                      double gate_probability = 0.99);
  /// The same for range-bearing sensings, used directly through the nonlinear measurement model
  /// (several sensings are merged in polar coordinates first).
  Expected<SensingReport<Pose>> sense_polar(FrameId from, FrameId to,
                                            std::span<const PolarSensing> sensings,
                                            double gate_probability = 0.99);

  /// The AT relative(a, b) before and after a proposed sensing of the relation i → j with
  /// covariance `sensing_cov` (parent-frame convention, as an AT's), from the joint marginal of
  /// frames {a, b, i, j}, and the probability of b in a convex region before and after (an Error
  /// for a region that is not convex). The map is not changed.
  Expected<Plan<Pose>> plan(FrameId i, FrameId j, const Covariance& sensing_cov, FrameId a,
                            FrameId b, const std::optional<Polygon>& region = {}) const;

  /// The ATs and frames seen so far (the sensings that passed their gate included, as ATs named
  /// "sensing<k>"; polar sensings are not ATs and are not in it).
  /// Room for this many frames and ATs (a replay knows them in advance), so that the map's
  /// storage is not grown by doubling.
  void reserve(int frames, int ats);

  const Network<Pose>& network() const;
  bool started() const;
  bool linear() const;  ///< the map has no angular error
  FrameId reference() const;
  /// The current estimate of a frame's pose (relative to the reference's frame) and of all.
  Pose pose(FrameId f) const;
  std::vector<Pose> poses() const;
  /// The AT of b relative to a with its covariance (cross-covariance included).
  Expected<ApproxTransform<Pose>> relative(FrameId a, FrameId b) const;
  /// The joint covariance of the frames' global poses (Pose::kDof rows per frame, in the order
  /// given; zero for the reference frame and, in a map without angular error, for rotations).
  Expected<Eigen::MatrixXd> joint_marginal(std::span<const FrameId> frames) const;
  /// A range-bearing sensing of `to` from `from` as a measurement through the nonlinear model
  /// (Appendix B), without a gate (sense_polar() gates). Like add(), a failing step leaves the
  /// map as it was; a map without angular error refuses it.
  Expected<StepReport> add_polar(FrameId from, FrameId to, const PolarSensing& sensing);
  /// χ² of all updates at the current estimate (g2o's error definition, as the batch's).
  double chi2() const;
  /// Re-linearises and solves until χ² stops decreasing (relative change below `tolerance`) —
  /// the final step of a log, after which the estimate is the batch estimator's optimum.
  /// Returns the number of re-linearisations. Stopping at `max_iterations` without converging
  /// is not an error, but estimate() then reports StopReason::kIterationLimit (and
  /// solution_warnings() says so) until a relinearise() converges.
  Expected<int> relinearise(int max_iterations = 50, double tolerance = 1e-12);
  /// The current estimate in the batch estimator's form (for the marginals, writers, reports):
  /// its reason is kLinear without angular error, kIterationLimit after a relinearise() that
  /// did not converge, else kConverged.
  Estimate<Pose> estimate() const;
  RecursiveStatistics statistics() const;

 private:
  void count_rejected();  // the sensing procedure's tally of gated-out sensings
  int next_sensing();     // 1, 2, ...: the names of the sensings taken as ATs
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// What replay() did with one sensing (or several of one relation, merged): Section 6.2's
/// feasibility (where the sensor's frame has a field of view), the χ² gate, the update.
struct SensingOutcome {
  /// The sensing's name; for sensings merged, the first's (with "+N" when N more were merged).
  /// A sensing its own gate rejected has an outcome of its own.
  std::string name;
  int line = 0;
  AtId at = -1;      ///< the (first) AT of the network, −1 for a range-bearing sensing
  bool loop_closure = false;  ///< a loop closure gated by gate_loop_closures (not a sensing)
  int merged = 1;
  bool polar = false;
  bool applied = false;  ///< false: rejected by the gate (or not usable), the map unchanged
  double distance_squared = 0.0, threshold = 0.0;
  std::optional<Feasibility> feasibility;
  std::string note;  ///< e.g. "first sighting: taken as an AT" or why it was not usable
};

struct ReplayReport {
  std::vector<SensingOutcome> sensings;
};

/// Replays a network's ATs in their order through a new recursive estimator, starting from the
/// network's reference (its FIX frame, or its first frame, at its file pose). An AT between two
/// frames not yet in the map waits until one of them is. Sensings (AtKind::kSensing ATs and the
/// network's range-bearing records) between frames already in the map go through Section 6.2:
/// consecutive sensings of one relation are gated each, those that pass merged and gated again
/// (RecursiveEstimator::sense), feasibility is assessed where the sensor's frame has a field of
/// view, and the χ² gate at `options.gate_probability` decides; a rejected
/// sensing leaves the map unchanged and is reported in `report`. A sensing that reaches a new
/// frame (a first sighting) enters as an AT. `after_each` (may be empty) is called after every
/// AT added with its index and report. Errors name the AT and its line; ATs never reached from
/// the reference are an error listing them. With options.gate_loop_closures, the loop closures
/// are gated too; the rejected ones (only) are reported, marked loop_closure.
/// A frame of a replayed map by its name in the network replayed (the map numbers its frames in
/// log order), or the Error "frame 'NAME' is not reached by any AT in log order".
template <class Pose>
Expected<FrameId> map_frame(const RecursiveEstimator<Pose>& map, const std::string& name);

template <class Pose>
Expected<RecursiveEstimator<Pose>> replay(
    const Network<Pose>& network, const RecursiveOptions& options = {},
    const std::function<void(AtId, const StepReport&, const RecursiveEstimator<Pose>&)>&
        after_each = {},
    ReplayReport* report = nullptr);

}  // namespace atnet::graph
