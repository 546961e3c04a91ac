/// @file
/// @brief The paper's Section 5 procedure: reduce a network of ATs to the single AT between two
/// marked frames by series (compounding) and parallel (merging) steps, with the Delta-Y transform
/// for irreducible networks and loop deletion as the last resort.
///
/// 1. Prune: keep only the ATs that lie on some simple path between the marked frames (the blocks
///    of the block-cut tree between them); dangling branches and loops hanging off a single frame
///    carry no information about the relation.
/// 2. Repeat: merge parallel ATs (⊗, Eqs. 8–10); compound through an unmarked frame with exactly
///    two ATs (⊕, reversing as needed).
/// 3. If more than one AT is left, the network is not series-parallel. Delta-Y (Fig. 4): a
///    triangle p, q, r with A: p→q, B: p→r, C: q→r becomes a star around a new frame X with
///    A' = A ⊗ (B ⊕ C^R), B' = B ⊗ (A ⊕ C), C' = C ⊗ (A^R ⊕ B); X has identity mean relative to
///    p and the arms' covariances are the half-sums Y_p = ½(A' + B' − C'), Y_q = ½(A' + C' − B'),
///    Y_r = ½(B' + C' − A') (all in p's frame). With scalar covariances (no angular error,
///    isotropic) this is an exact equivalence, as for resistor networks; in general it is not.
///    Only triangles with an unmarked corner of three ATs are transformed: that corner then has
///    two and a series step follows, so every transform removes an AT and the procedure ends.
/// 4. If neither finishes, delete a loop-forming AT (never a bridge: the marked frames stay
///    connected) whose removal gives the result with the least variance in the chosen
///    components (default: the position block), and continue with step 2. Cores of up to
///    `exhaustive_deletion_limit` ATs try every loop-forming AT (reducing the rest to the end for
///    each); larger cores delete greedily in rounds: the least certain ATs outside a
///    most-certain spanning tree of the core (so no round disconnects anything), 5% of the
///    core's independent loops per round, with steps 2–3 in between.
///
/// Reduction of a series-parallel network of n ATs takes O(n) expected time; a real log of 10⁴
/// frames with 10⁴ loops reduces in well under a second.
#pragma once

#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::graph {

enum class ReductionKind {
  kSeriesParallel,  ///< series and parallel steps sufficed
  kDeltaY,          ///< Delta-Y transforms were needed
  kDeletion,        ///< ATs had to be deleted
};

/// What the reducer may do when series and parallel steps cannot finish.
enum class ReduceStrategy {
  kAuto,    ///< Delta-Y, then deletion where Delta-Y cannot finish (the paper's order)
  kDeltaY,  ///< Delta-Y only: an Error if it cannot finish
  kDelete,  ///< deletion only (the paper's cruder fallback; on Fig. 3, "delete C")
};

struct ReduceOptions {
  ReduceStrategy strategy = ReduceStrategy::kAuto;
  /// Components whose variances a deletion minimises (indices into the AT's covariance). Empty:
  /// the position block (x, y in 2-D; x, y, z in 3-D).
  std::vector<int> minimise;
  /// Cores with up to this many ATs try every deletion; larger ones delete greedily (above).
  int exhaustive_deletion_limit = 60;
  /// Tolerance for merging exactly known components (approx_transform.hpp).
  double exact_tolerance = 1e-9;
  /// Keep a description of every step in Reduction::steps (off: only the counts).
  bool record_steps = false;
  /// Delta-Y's merged sides: the one-pass formulas above (the paper's), or iterated to
  /// consistent means (delta_y_transform's `consistent`).
  bool consistent_delta_y = false;
};

/// The component names `minimise` may use: x y theta (2-D); x y z rx ry rz (3-D, the rotation
/// vector's components). An Error naming the unknown one and listing the valid names.
template <class Pose>
Expected<std::vector<int>> components_named(const std::vector<std::string>& names);

template <class Pose>
struct Reduction {
  ApproxTransform<Pose> at;       ///< the pose of `to` relative to `from`
  std::string expression;         ///< in the paper's notation, e.g. (A^R ⊕ B) ⊗ C ⊗ (D ⊕ E)
  std::string expression_ascii;   ///< the same with + for ⊕ and * for ⊗
  std::vector<std::string> used;  ///< the network's ATs the result depends on
  /// ATs deleted to break irreducible loops, each as the expression it stood for at the time
  /// (an AT of the file, or what earlier steps made of it; long ones are shortened with …).
  std::vector<std::string> deleted;
  std::vector<std::string> pruned;  ///< ATs on no path between the frames
  ReductionKind kind = ReductionKind::kSeriesParallel;
  int series_steps = 0;
  int parallel_steps = 0;
  int delta_y_steps = 0;
  int deletion_rounds = 0;          ///< exhaustive choices, or greedy rounds
  int clipped = 0;                  ///< Delta-Y half-sums that were indefinite, clipped to PSD
  /// With consistent_delta_y: triangles kept at the one-pass sides (a side with a singular
  /// covariance, or an iteration that did not converge).
  int delta_y_one_pass = 0;
  std::vector<std::string> steps;   ///< with ReduceOptions::record_steps: one line per step
};

/// Reduces the network between `from` and `to`. Errors: the same frame twice, frames in different
/// components, conflicting exact ATs (naming the expression), an overflow, and with
/// ReduceStrategy::kDeltaY a network that Delta-Y cannot finish.
template <class Pose>
Expected<Reduction<Pose>> reduce(const Network<Pose>& network, FrameId from, FrameId to,
                                 const ReduceOptions& options = {});

/// The Delta-Y transform of one triangle p, q, r with A: p→q, B: p→r, C: q→r (Fig. 4).
template <class Pose>
struct DeltaY {
  ApproxTransform<Pose> merged_a, merged_b, merged_c;  ///< A', B', C'
  ApproxTransform<Pose> p_to_x, x_to_q, x_to_r;        ///< the star's arms
  bool clipped = false;  ///< a half-sum covariance was indefinite and was clipped to PSD
  int iterations = 0;    ///< consistent: Gauss-Newton iterations taken (0: the one-pass sides)
};
/// An Error if the triangle holds conflicting exact ATs.
///
/// `consistent`: with angular error the one-pass sides do not fit together (A' ⊕ C' ≠ B': each
/// merge is linearised at its own means). Iterating the merges to their fixed point is the
/// least-squares estimate of the triangle's corners q and r relative to p from the three ATs
/// (residuals minus(X_q, A), minus(X_r, B), minus(X_q⁻¹ X_r, C), weighted by the inverse
/// covariances, first-order Jacobians as in the merge), solved by Gauss-Newton from the one-pass
/// means; the sides are then X_q, X_r and X_q⁻¹ X_r with covariances from the joint covariance
/// of the corners, and A' ⊕ C' = B' holds exactly. Without angular error it is the one-pass
/// result. Where a side's covariance is singular (an exactly known component) or the iteration
/// does not converge, the one-pass sides are kept (iterations = 0).
template <class Pose>
Expected<DeltaY<Pose>> delta_y_transform(const ApproxTransform<Pose>& a,
                                         const ApproxTransform<Pose>& b,
                                         const ApproxTransform<Pose>& c,
                                         double exact_tolerance = 1e-9, bool consistent = false);

/// True if the network between the two frames reduces by series and parallel steps alone (the
/// test stops where those steps do).
template <class Pose>
Expected<bool> is_series_parallel(const Network<Pose>& network, FrameId from, FrameId to);

/// The ATs that lie on some simple path between two frames (step 1), as AT ids.
template <class Pose>
std::vector<AtId> ats_between(const Network<Pose>& network, FrameId from, FrameId to);

/// The ATs between two frames when they form a single chain, in order from `from` to `to`, each
/// flagged when it points backwards (to be reversed). An Error, naming a frame, when the
/// network between them has parallel ATs or loops (the reducer is then the tool).
struct Chain {
  std::vector<AtId> ats;
  std::vector<bool> reversed;
};
template <class Pose>
Expected<Chain> chain_between(const Network<Pose>& network, FrameId from, FrameId to);

}  // namespace atnet::graph
