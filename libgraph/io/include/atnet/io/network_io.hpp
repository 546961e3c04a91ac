/// @file
/// @brief Reading and writing AT networks: g2o, TORO and atnet's native format.
///
/// The format is detected from the records' tags, never from the file name (files named .g2o may
/// hold TORO records). Conventions converted on reading:
/// - g2o EDGE_SE2 / EDGE_SE3:QUAT store an information matrix over the error Z⁻¹·(Xi⁻¹·Xj) in the
///   measurement's local frame ([x y θ]; [t; q_vec] with q_vec ≈ φ/2). The AT's covariance is that
///   error's covariance rotated into the parent frame: diag(R_Z, 1) in 2-D, diag(R_Z, 2 R_Z) in
///   3-D.
/// - TORO EDGE2 uses g2o's 2-D convention with the information entries in the order
///   xx xy yy θθ xθ yθ; EDGE3's information is over (x y z roll pitch yaw) treated as additive
///   parameter noise, mapped to [δt; δφ] at the measurement (rpy.hpp).
/// - The native format (README.md) holds covariances directly in the paper's convention.
/// The file's information matrix is kept with each AT (FileNoise) so χ² can be reported exactly as
/// the file's tool defines it, and so writers reproduce it bit for bit.
///
/// Every error names the source, the line and the problem: "intel.g2o:17: EDGE_SE2 has 9 fields,
/// needs 11". A file holds one format: g2o and TORO records may mix (both name frames by number),
/// native records (frames by name) may not be mixed with either.
#pragma once

#include <map>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "atnet/expected.hpp"
#include "atnet/graph/network/network.hpp"
#include "atnet/graph/options.hpp"

namespace atnet::io {

/// The magnitudes the readers accept; a larger value is an error naming the line. No robot's log
/// comes near them (a geodetic ECEF position is 6.4e6 m), and within them the first-order algebra
/// cannot overflow double precision: a compounded covariance entry stays below about
/// kMaxTranslation² · kMaxVariance = 1e36 per AT.
inline constexpr double kMaxTranslation = 1e9;  ///< |x|, |y|, |z| of a pose or AT, metres
inline constexpr double kMaxAngle = 1e4;        ///< |θ|, roll, pitch, yaw, before wrapping
inline constexpr double kMaxVariance = 1e18;    ///< covariance entries (σ up to 1e9)
inline constexpr double kMaxInformation = 1e18;  ///< information entries

enum class Format { kNative, kG2o, kToro };
/// native g2o toro (graph::word(format), graph::parse_option<Format>).
std::span<const graph::Word<Format>> words(Format);

struct ReadOptions {
  /// Skip ATs that are bad (unparsable numbers, non-positive-definite information, unknown
  /// endpoints, self-loops) and report each, instead of failing on the first.
  bool skip_bad_ats = false;
  /// Replace each g2o (and TORO 2-D) AT's information by its isotropic reduction, SE-Sync's κ
  /// and τ (graph/batch/certify.hpp's isotropic_weights and isotropic_information), before it
  /// is checked: a matrix that is not positive definite is read where its translation and
  /// rotation blocks are (cubicle.g2o's 5,021). TORO 3-D records are refused; native ATs keep
  /// their covariances (with a warning).
  bool isotropic = false;
};

struct ReadReport {
  std::string source;
  Format format = Format::kNative;
  int dimension = 2;
  int lines = 0;
  int vertex_records = 0;
  std::map<std::string, int> skipped_tags;  ///< unknown record tags and how often they occurred
  std::vector<std::string> skipped_ats;     ///< one "source:line: problem" per skipped AT
  std::vector<std::string> warnings;        ///< e.g. a pose near gimbal lock
};

/// The report for a person, one line each: "warning: W" for each warning, "skipped: S" for the
/// first 10 skipped ATs and a count of the rest, and "SOURCE: skipped N records with unknown
/// tags".
std::vector<std::string> read_notes(const ReadReport& report);

template <class Pose>
struct Loaded {
  graph::Network<Pose> network;
  ReadReport report;
};
using AnyNetwork = std::variant<Loaded<Pose2>, Loaded<Pose3>>;

/// Parses the text of a network file; `source` names it in messages.
Expected<AnyNetwork> parse_network(std::string_view text, const std::string& source,
                                   const ReadOptions& options = {});

/// Reads and parses a file.
Expected<AnyNetwork> read_network(const std::string& path, const ReadOptions& options = {});

/// The same for a network of a known dimension: `read_network<Pose2>(path)` is an Error naming
/// the file when it holds a 3-D network (and `<Pose3>` for a 2-D one).
template <class Pose>
Expected<Loaded<Pose>> read_network(const std::string& path, const ReadOptions& options = {});
template <class Pose>
Expected<Loaded<Pose>> parse_network(std::string_view text, const std::string& source,
                                     const ReadOptions& options = {});

/// Serialises a network in a format, every number to full double precision. g2o and TORO need
/// integer frame names; an AT without a file noise model is written with the information of its
/// covariance (which must then be positive definite).
template <class Pose>
Expected<std::string> write_network(const graph::Network<Pose>& network, Format format);

/// Writes `content` to `path` through a temporary file in the same folder and a rename, so an
/// interrupted run leaves no half-written file. Refuses to replace an existing file unless
/// `overwrite`.
Status write_file_atomic(const std::string& path, std::string_view content, bool overwrite);

/// Reads a whole file; the error names the path and the system's reason.
Expected<std::string> read_file(const std::string& path);

}  // namespace atnet::io
