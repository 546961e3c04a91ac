/// @file
/// @brief A network of approximate transformations between named frames.
///
/// Frames are nodes addressed by name (a g2o/TORO id becomes the name "17"); ATs are directed,
/// named edges: the AT `from → to` is the pose of `to` relative to `from` with its covariance in
/// the paper's parent-frame convention (approx_transform.hpp). Parallel ATs (same pair, either
/// direction) are allowed; self-loops are not. A network is 2-D (Pose2) or 3-D (Pose3), never
/// mixed. Frames may carry an initial pose estimate (from a file) and may be fixed (g2o FIX).
#pragma once

#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/expected.hpp"
#include "atnet/sensing.hpp"

namespace atnet::graph {

using FrameId = int;
using AtId = int;

template <class Pose>
struct Frame {
  std::string name;
  std::optional<Pose> initial;  ///< the pose relative to the file's global frame, if given
  bool fixed = false;
  /// A sensor's field of view in this frame (x-y plane), for Section 6.2's feasibility step.
  std::optional<FieldOfView> field_of_view;
};

/// The noise model an AT had in its file, kept so that χ² can be reported exactly as the file's
/// tool defines it. For g2o and TORO files: the information matrix over the measurement's local
/// error (g2o: [x y θ] in 2-D, [t; q_vec] in 3-D; TORO 3-D: [t; roll pitch yaw]).
enum class NoiseModel {
  kG2oLocal,  ///< g2o (and TORO 2-D): over the local error, [x y θ] or [t; q_vec]
  kToroRpy,   ///< TORO 3-D: over (x y z roll pitch yaw) as parameter noise
};

template <class Pose>
struct FileNoise {
  typename Pose::Covariance information;
  NoiseModel model = NoiseModel::kG2oLocal;
};

/// What an AT of a log is: a motion or measurement that every estimator takes as it is, or a
/// sensing (Section 6.2) that the recursive estimator merges with its neighbours of the same
/// relation and passes through the χ² gate first. The global estimator and the reducer take a
/// sensing as an ordinary AT.
enum class AtKind { kAt, kSensing };

template <class Pose>
struct Edge {
  std::string name;
  FrameId from = -1;
  FrameId to = -1;
  ApproxTransform<Pose> at;  ///< pose of `to` in `from`, covariance in `from`
  std::optional<FileNoise<Pose>> file_noise;
  int line = 0;  ///< the line of the file it came from (0 if built in code)
  AtKind kind = AtKind::kAt;
  std::string tag;  ///< its record's tag in the file (EDGE_SE2, EDGE2, at, ...); empty in code
};

/// A range-bearing sensing of frame `to`'s origin from frame `from` (2-D: range, bearing; 3-D:
/// range, azimuth, elevation, as atnet/polar.hpp) with its covariance in that order. It fixes a
/// position only, so it is not an AT: the recursive estimator uses it through the nonlinear
/// measurement model; the global estimator and the reducer do not use it.
struct PolarRecord {
  std::string name;
  FrameId from = -1, to = -1;
  Eigen::VectorXd z;
  Eigen::MatrixXd cov;
  int line = 0;
  int after_ats = 0;  ///< its place in the log: after this many ATs
};

template <class Pose>
class Network {
 public:
  using PoseType = Pose;
  static constexpr int kDimension = Pose::kDof == 3 ? 2 : 3;

  /// Adds a frame; an Error if the name is empty or already used.
  Expected<FrameId> add_frame(const std::string& name, std::optional<Pose> initial = {});
  /// The frame of this name, adding it if new.
  FrameId frame_id(const std::string& name);
  std::optional<FrameId> find_frame(const std::string& name) const;
  /// The frame of this name, or the Error "no frame named 'NAME'" (every face adds its context:
  /// the file, the option).
  Expected<FrameId> frame_named(const std::string& name) const;

  /// Adds the AT from → to; an Error for a self-loop, an unknown frame id, or a duplicate name.
  /// An empty name becomes "e<index>".
  Expected<AtId> add_at(const std::string& name, FrameId from, FrameId to,
                        const ApproxTransform<Pose>& at,
                        std::optional<FileNoise<Pose>> file_noise = {}, int line = 0);
  std::optional<AtId> find_at(const std::string& name) const;

  /// The log's range-bearing sensings, in file order.
  const std::vector<PolarRecord>& polar_sensings() const { return polar_; }
  std::vector<PolarRecord>& polar_sensings() { return polar_; }

  const std::vector<Frame<Pose>>& frames() const { return frames_; }
  std::vector<Frame<Pose>>& frames() { return frames_; }
  const std::vector<Edge<Pose>>& ats() const { return ats_; }
  std::vector<Edge<Pose>>& ats() { return ats_; }
  const Frame<Pose>& frame(FrameId id) const { return frames_[id]; }
  const Edge<Pose>& at(AtId id) const { return ats_[id]; }
  int frame_count() const { return static_cast<int>(frames_.size()); }
  int at_count() const { return static_cast<int>(ats_.size()); }

  /// Removes the ATs after the first `ats` and the frames after the first `frames` (the newest:
  /// undoing additions). The remaining ATs must not refer to a removed frame.
  void truncate(int frames, int ats);

  /// Reserves room for this many frames and ATs.
  void reserve(int frames, int ats) {
    frames_.reserve(frames);
    ats_.reserve(ats);
    frame_index_.reserve(frames);
  }

  /// The ATs touching each frame (each AT listed at both ends).
  std::vector<std::vector<AtId>> incidence() const;

  /// Connected components (ignoring direction): component index per frame, and their count.
  struct Components {
    std::vector<int> of_frame;
    int count = 0;
  };
  Components components() const;

  /// True if a chain of ATs relates the two frames (the only pairs a query can answer).
  bool connected(FrameId a, FrameId b) const;

  /// The frames marked fixed.
  std::vector<FrameId> fixed_frames() const;

 private:
  std::vector<Frame<Pose>> frames_;
  std::vector<Edge<Pose>> ats_;
  std::unordered_map<std::string, FrameId> frame_index_;
  std::unordered_map<std::string, AtId> at_index_;
  std::vector<PolarRecord> polar_;
};

using Network2 = Network<Pose2>;
using Network3 = Network<Pose3>;

}  // namespace atnet::graph
