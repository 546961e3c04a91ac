// Reading networks (network_io.hpp): the format and dimension sniffed from the first records
// that say, then one parser for the three formats' records (g2o, TORO, native), building the
// network and its read report.
#include <sys/stat.h>

#include <cerrno>
#include <fstream>
#include <limits>
#include <optional>
#include <unordered_map>

#include "atnet/covariance.hpp"
#include "atnet/graph/batch/certify.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/rpy.hpp"
#include "lexer.hpp"

namespace atnet::io {
namespace {

using graph::FileNoise;
using graph::Network;
using graph::NoiseModel;
using namespace detail;  // (the lexer's tokens, numbers and tags)

// Decides the format and dimension from the first records that say.
struct Sniff {
  bool native = false;
  int dimension = 0;
  Format format = Format::kNative;
};

Sniff sniff(std::string_view text) {
  Sniff s;
  LineReader lines(text);
  std::string_view line;
  std::vector<std::string_view> tok;
  bool format_known = false;
  while (lines.next(line)) {
    split(line, tok);
    if (tok.empty()) continue;
    const Tag g2o = tag_of(tok[0], false);
    if (!format_known) {
      if (g2o == Tag::kVertexSe2 || g2o == Tag::kEdgeSe2 || g2o == Tag::kVertexSe3 ||
          g2o == Tag::kEdgeSe3 || g2o == Tag::kFix) {
        s.format = Format::kG2o, format_known = true;
      } else if (g2o != Tag::kUnknown) {
        s.format = Format::kToro, format_known = true;
      } else if (tag_of(tok[0], true) != Tag::kUnknown) {
        s.format = Format::kNative, s.native = true, format_known = true;
      }
    }
    if (format_known && !s.native && dimension_of(g2o)) {
      s.dimension = dimension_of(g2o);
      return s;
    }
    if (s.native) {
      const Tag t = tag_of(tok[0], true);
      if (t == Tag::kDimension && tok.size() >= 2) {
        s.dimension = tok[1] == "3" ? 3 : tok[1] == "2" ? 2 : 0;
        return s;
      }
      if (t == Tag::kAt || t == Tag::kSense || t == Tag::kSensePolar) {
        std::size_t n = 0;
        for (std::size_t i = 4; i < tok.size(); ++i, ++n)
          if (tok[i] == "cov" || tok[i] == "sigma" || tok[i] == "exact") break;
        s.dimension = t == Tag::kSensePolar ? (n == 3 ? 3 : 2) : (n == 7 ? 3 : 2);
        return s;
      }
      if (t == Tag::kFrame && tok.size() > 2) {
        s.dimension = tok.size() - 2 == 7 ? 3 : 2;
        return s;
      }
    }
  }
  if (s.dimension == 0) s.dimension = 2;
  return s;
}

template <class Pose>
class Parser {
 public:
  Parser(std::string_view text, const std::string& source, const ReadOptions& options, Sniff s)
      : text_(text), source_(source), options_(options), sniff_(s) {}

  Expected<Loaded<Pose>> run();

 private:
  static constexpr int kDim = Pose::kDof == 3 ? 2 : 3;
  void record(const std::vector<std::string_view>& t, int line);
  void vertex(const std::vector<std::string_view>& t, int line, Tag tag);
  void edge(const std::vector<std::string_view>& t, int line, Tag tag);
  void native_frame(const std::vector<std::string_view>& t, int line);
  void native_at(const std::vector<std::string_view>& t, int line, graph::AtKind at_kind);
  void native_polar(const std::vector<std::string_view>& t, int line);
  void native_fov(const std::vector<std::string_view>& t, int line);
  Pose parse_pose(const std::vector<std::string_view>& t, std::size_t at, int line, bool rpy);
  void need(const std::vector<std::string_view>& t, std::size_t n, int line) const;
  void fail_or_skip(const LineError& e);
  std::string where(int line) const { return source_ + ":" + std::to_string(line) + ": "; }
  double angle(double a) const { return degrees_ ? deg_to_rad(a) : a; }

  std::string_view text_;
  std::string source_;
  ReadOptions options_;
  Sniff sniff_;
  Loaded<Pose> out_;
  std::vector<bool> by_vertex_;  // frame defined by a vertex record
  std::vector<std::pair<std::string, int>> fixes_;
  // An AT waiting for the end of the file (so that vertices may follow edges). Endpoints are
  // numeric ids (g2o, TORO) or names (native).
  struct PendingEdge {
    std::string name;
    long long from_id = -1, to_id = -1;
    std::string from, to;
    ApproxTransform<Pose> at;
    std::optional<FileNoise<Pose>> noise;
    int line;
    graph::AtKind kind = graph::AtKind::kAt;
    std::string tag;
  };
  // A range-bearing sensing or a field of view waiting for the end of the file (frames by name).
  struct PendingPolar {
    graph::PolarRecord record;
    std::string from, to;
    std::size_t after_edges;  // its place among edges_
  };
  struct PendingFov {
    std::string frame;
    FieldOfView fov;
    int line;
  };
  std::vector<PendingPolar> polars_;
  std::vector<PendingFov> fovs_;
  // The frame of a numeric id, created on first use; by_id_ avoids hashing strings per record.
  // Numeric ids never meet named frames: record() refuses g2o and TORO records in a native file.
  graph::FrameId frame_of_id(long long id, int line) {
    auto [it, inserted] = by_id_.try_emplace(id, -1);
    if (inserted) {
      auto added = out_.network.add_frame(std::to_string(id));
      if (!added) throw LineError{line, added.error().message};
      it->second = *added;
      by_vertex_.push_back(false);
    }
    return it->second;
  }
  std::unordered_map<long long, graph::FrameId> by_id_;
  std::vector<PendingEdge> edges_;
  bool degrees_ = false;
  bool saw_dimension_ = false;
  int edges_without_information_ = 0;
  bool native_kept_warned_ = false;
  std::vector<LineError> bad_ats_;
};

template <class Pose>
void Parser<Pose>::need(const std::vector<std::string_view>& t, std::size_t n, int line) const {
  if (t.size() < n) {
    throw LineError{line, std::string(t[0]) + " has " + std::to_string(t.size()) +
                              " fields, needs " + std::to_string(n)};
  }
  if (t.size() > n) {
    throw LineError{line, std::string(t[0]) + " has " + std::to_string(t.size()) +
                              " fields, expected " + std::to_string(n) + " (extra " + quoted(t[n]) +
                              ")"};
  }
}

template <class Pose>
Pose Parser<Pose>::parse_pose(const std::vector<std::string_view>& t, std::size_t at, int line,
                              bool rpy) {
  if constexpr (kDim == 2) {
    (void)rpy;
    return Pose2(parse_bounded(t[at], line, "x", kMaxTranslation),
                 parse_bounded(t[at + 1], line, "y", kMaxTranslation),
                 angle(parse_bounded(t[at + 2], line, "theta", kMaxAngle)));
  } else {
    const Eigen::Vector3d p(parse_bounded(t[at], line, "x", kMaxTranslation),
                            parse_bounded(t[at + 1], line, "y", kMaxTranslation),
                            parse_bounded(t[at + 2], line, "z", kMaxTranslation));
    if (rpy) {
      const double r = parse_bounded(t[at + 3], line, "roll", kMaxAngle);
      const double pi = parse_bounded(t[at + 4], line, "pitch", kMaxAngle);
      const double y = parse_bounded(t[at + 5], line, "yaw", kMaxAngle);
      return Pose3(p, quaternion_from_rpy(r, pi, y));
    }
    return Pose3(p, parse_quaternion(t, at + 3, line));
  }
}

template <class Pose>
void Parser<Pose>::fail_or_skip(const LineError& e) {
  // Bad ATs are collected either way: skipped and reported, or (by default) the file fails at
  // the end with all of them listed, so one run shows every bad line.
  if (options_.skip_bad_ats) {
    out_.report.skipped_ats.push_back(where(e.line) + e.message);
  } else {
    bad_ats_.push_back(e);
  }
}

template <class Pose>
void Parser<Pose>::vertex(const std::vector<std::string_view>& t, int line, Tag tag) {
  const bool rpy = tag == Tag::kVertex3;
  need(t, kDim == 2 ? 5 : (rpy ? 8 : 9), line);
  const long long id = parse_id(t[1], line);
  const Pose pose = parse_pose(t, 2, line, rpy);
  ++out_.report.vertex_records;
  const graph::FrameId f = frame_of_id(id, line);
  if (by_vertex_[f]) throw LineError{line, "duplicate vertex " + std::to_string(id)};
  out_.network.frames()[f].initial = pose;
  by_vertex_[f] = true;
}

template <class Pose>
void Parser<Pose>::edge(const std::vector<std::string_view>& t, int line, Tag tag) {
  const bool toro = tag == Tag::kEdge2 || tag == Tag::kEdge3;
  const bool rpy = tag == Tag::kEdge3;
  const std::size_t pose_fields = kDim == 2 ? 3 : (rpy ? 6 : 7);
  const std::size_t info_fields = kDim == 2 ? 6 : 21;
  const std::size_t n = 3 + pose_fields + info_fields;
  try {
    // TORO-3D-like files (GTSAM's sphere_smallnoise.graph) give EDGE3 without information: unit
    // information is assumed, and the report says how often.
    const bool no_info = rpy && t.size() == 3 + pose_fields;
    if (!no_info) need(t, n, line);
    const long long from = parse_id(t[1], line), to = parse_id(t[2], line);
    if (from == to) {
      throw LineError{line, "self-loop: edge from vertex " + std::to_string(from) + " to itself"};
    }
    ApproxTransform<Pose> at;
    at.mean = parse_pose(t, 3, line, rpy);
    typename Pose::Covariance info;
    const std::size_t k = 3 + pose_fields;
    if constexpr (kDim == 2) {
      if (toro) {  // xx xy yy θθ xθ yθ
        double v[6];
        for (int i = 0; i < 6; ++i)
          v[i] = parse_bounded(t[k + i], line, "information entry", kMaxInformation);
        info << v[0], v[1], v[4], v[1], v[2], v[5], v[4], v[5], v[3];
      } else {
        info = upper_triangle<3>(t, k, line, "information entry", kMaxInformation);
      }
    } else if (no_info) {
      info.setIdentity();
      if (++edges_without_information_ == 1) {
        out_.report.warnings.push_back(where(line) +
                                       "EDGE3 without information entries: unit information "
                                       "assumed for this and every such edge");
      }
    } else {
      info = upper_triangle<6>(t, k, line, "information entry", kMaxInformation);
    }
    if (options_.isotropic) {
      const std::string what = "edge " + std::to_string(from) + " -> " + std::to_string(to);
      if (rpy) {
        throw LineError{line, what + ": the isotropic option reduces information over g2o's "
                                     "[t; q] error, not EDGE3's roll-pitch-yaw information "
                                     "(convert the file to g2o)"};
      }
      auto w = graph::isotropic_weights<Pose>(info);
      if (!w) throw LineError{line, what + ": " + w.error().message};
      info = graph::isotropic_information<Pose>(w.value());
    }
    const NoiseModel model = rpy ? NoiseModel::kToroRpy : NoiseModel::kG2oLocal;
    auto cov = graph::covariance_from_information(at.mean, info, model);
    if (!cov) {
      throw LineError{line, "edge " + std::to_string(from) + " -> " + std::to_string(to) + ": " +
                                cov.error().message};
    }
    at.cov = cov.value();
    if (at.cov.diagonal().maxCoeff() > kMaxVariance) {
      throw LineError{line, "edge " + std::to_string(from) + " -> " + std::to_string(to) +
                                ": the information is so small that a variance exceeds " +
                                num(kMaxVariance)};
    }
    if constexpr (kDim == 3) {
      if (rpy &&
          std::abs(std::abs(rpy_from_quaternion(at.mean.q)(1)) - M_PI / 2) < kDefaultGimbalMargin) {
        out_.report.warnings.push_back(where(line) +
                                       "pitch is near ±90°: the roll-pitch-yaw information is "
                                       "unreliable there");
      }
    }
    edges_.push_back({"", from, to, "", "", at, FileNoise<Pose>{info, model}, line,
                      graph::AtKind::kAt, std::string(t[0])});
  } catch (const LineError& e) {
    fail_or_skip(e);
  }
}

template <class Pose>
void Parser<Pose>::native_frame(const std::vector<std::string_view>& t, int line) {
  if (t.size() != 2 && t.size() != 2 + (kDim == 2 ? 3 : 7)) {
    throw LineError{line, "frame needs a name, optionally followed by a pose of " +
                              std::to_string(kDim == 2 ? 3 : 7) + " numbers; got " +
                              std::to_string(t.size() - 1) + " fields"};
  }
  const std::string name(t[1]);
  std::optional<Pose> initial;
  if (t.size() > 2) initial = parse_pose(t, 2, line, false);
  auto& net = out_.network;
  if (auto f = net.find_frame(name)) {
    if (by_vertex_[*f]) throw LineError{line, "duplicate frame '" + name + "'"};
    net.frames()[*f].initial = initial;
    by_vertex_[*f] = true;
    return;
  }
  net.add_frame(name, initial);
  by_vertex_.push_back(true);
}

template <class Pose>
void Parser<Pose>::native_at(const std::vector<std::string_view>& t, int line,
                             graph::AtKind at_kind) {
  constexpr std::size_t kPose = kDim == 2 ? 3 : 7;
  constexpr int kN = Pose::kDof;
  if (options_.isotropic && !native_kept_warned_) {
    native_kept_warned_ = true;
    out_.report.warnings.push_back(where(line) +
                                   "the isotropic option reduces information matrices: this "
                                   "and every native AT keep their covariances as written");
  }
  try {
    if (t.size() < 4 + kPose + 1) {
      throw LineError{line, std::string(t[0]) + " needs: NAME FROM TO, a pose of " +
                                std::to_string(kPose) +
                                " numbers, then 'cov', 'sigma' or 'exact'; got " +
                                std::to_string(t.size() - 1) + " fields"};
    }
    const std::string name(t[1]), from(t[2]), to(t[3]);
    if (from == to)
      throw LineError{line, "self-loop: AT '" + name + "' from '" + from + "' to itself"};
    ApproxTransform<Pose> at;
    at.mean = parse_pose(t, 4, line, false);
    const std::size_t k = 4 + kPose;
    const std::string_view kind = t[k];
    if (kind == "cov") {
      const std::size_t want = k + 1 + kN * (kN + 1) / 2;
      if (t.size() != want) {
        throw LineError{line, "cov needs " + std::to_string(kN * (kN + 1) / 2) +
                                  " upper-triangle entries, got " +
                                  std::to_string(t.size() - k - 1)};
      }
      at.cov = upper_triangle<kN>(t, k + 1, line, "covariance entry", kMaxVariance);
    } else if (kind == "sigma") {
      if (t.size() != k + 1 + kN) {
        throw LineError{line, "sigma needs " + std::to_string(kN) + " standard deviations, got " +
                                  std::to_string(t.size() - k - 1)};
      }
      typename Pose::Tangent s;
      for (int i = 0; i < kN; ++i) {
        s(i) = parse_bounded(t[k + 1 + i], line, "standard deviation", std::sqrt(kMaxVariance));
        if (s(i) < 0.0)
          throw LineError{line, "standard deviation " + quoted(t[k + 1 + i]) + " is negative"};
        if (i >= kN - (kDim == 2 ? 1 : 3)) s(i) = angle(s(i));
      }
      at.cov = s.cwiseAbs2().asDiagonal();
    } else if (kind == "exact") {
      if (t.size() != k + 1) throw LineError{line, "nothing may follow 'exact'"};
    } else {
      throw LineError{line,
                      "expected 'cov', 'sigma' or 'exact' after the pose, got " + quoted(kind)};
    }
    if (Status s = check_covariance(at.cov); !s) throw LineError{line, s.message()};
    edges_.push_back({name, -1, -1, from, to, at, std::nullopt, line, at_kind, std::string(t[0])});
  } catch (const LineError& e) {
    fail_or_skip(e);
  }
}

// sense_polar NAME FROM TO range bearing [elevation] (sigma s1 s2 [s3] | cov upper-triangle)
template <class Pose>
void Parser<Pose>::native_polar(const std::vector<std::string_view>& t, int line) {
  constexpr int kZ = kDim == 2 ? 2 : 3;  // (range, bearing) or (range, azimuth, elevation)
  const char* names[3] = {"range", kDim == 2 ? "bearing" : "azimuth", "elevation"};
  try {
    const std::size_t k = 4 + kZ;
    if (t.size() < k + 1) {
      throw LineError{line, "sense_polar needs: NAME FROM TO, " +
                                std::string(kDim == 2 ? "range bearing" : "range azimuth elevation") +
                                ", then 'cov' or 'sigma'; got " + std::to_string(t.size() - 1) +
                                " fields"};
    }
    graph::PolarRecord r;
    r.name = std::string(t[1]);
    r.line = line;
    if (t[2] == t[3]) throw LineError{line, "self-loop: sensing '" + r.name + "' of its own frame"};
    r.z.resize(kZ);
    for (int i = 0; i < kZ; ++i) {
      const double v = parse_bounded(t[4 + i], line, names[i], i == 0 ? kMaxTranslation : kMaxAngle);
      r.z(i) = i == 0 ? v : angle(v);
    }
    if (r.z(0) <= 0) throw LineError{line, "range " + quoted(t[4]) + " is not positive"};
    const std::string_view kind = t[k];
    r.cov = Eigen::MatrixXd::Zero(kZ, kZ);
    if (kind == "sigma") {
      if (t.size() != k + 1 + kZ) {
        throw LineError{line, "sigma needs " + std::to_string(kZ) + " standard deviations, got " +
                                  std::to_string(t.size() - k - 1)};
      }
      for (int i = 0; i < kZ; ++i) {
        double sd = parse_bounded(t[k + 1 + i], line, "standard deviation", std::sqrt(kMaxVariance));
        if (sd <= 0)
          throw LineError{line, "standard deviation " + quoted(t[k + 1 + i]) + " is not positive"};
        if (i > 0) sd = angle(sd);
        r.cov(i, i) = sd * sd;
      }
    } else if (kind == "cov") {
      if (t.size() != k + 1 + kZ * (kZ + 1) / 2) {
        throw LineError{line, "cov needs " + std::to_string(kZ * (kZ + 1) / 2) +
                                  " upper-triangle entries, got " + std::to_string(t.size() - k - 1)};
      }
      r.cov = upper_triangle<kZ>(t, k + 1, line, "covariance entry", kMaxVariance);
    } else {
      throw LineError{line, "expected 'cov' or 'sigma' after the sensing, got " + quoted(kind)};
    }
    if (Status st = check_positive_definite(r.cov); !st)
      throw LineError{line, "the sensing's covariance: " + st.message()};
    polars_.push_back({r, std::string(t[2]), std::string(t[3]), edges_.size()});
  } catch (const LineError& e) {
    fail_or_skip(e);
  }
}

// fov FRAME HALF_ANGLE MAX_RANGE [MIN_RANGE]: the field of view of a sensor in FRAME.
template <class Pose>
void Parser<Pose>::native_fov(const std::vector<std::string_view>& t, int line) {
  if (t.size() != 4 && t.size() != 5)
    throw LineError{line, "fov needs FRAME HALF_ANGLE MAX_RANGE [MIN_RANGE]"};
  FieldOfView f;
  f.half_angle = angle(parse_bounded(t[2], line, "half angle", kMaxAngle));
  f.max_range = parse_bounded(t[3], line, "range", kMaxTranslation);
  if (t.size() == 5) f.min_range = parse_bounded(t[4], line, "range", kMaxTranslation);
  if (Status st = check_field_of_view(f); !st) throw LineError{line, st.message()};
  fovs_.push_back({std::string(t[1]), f, line});
}

template <class Pose>
void Parser<Pose>::record(const std::vector<std::string_view>& t, int line) {
  const Tag tag = tag_of(t[0], sniff_.native);
  const int d = dimension_of(tag);
  if (sniff_.native && d) {
    // Native frames are names, g2o and TORO frames numbers: "0" could be either, so a file
    // holds one format.
    throw LineError{line, std::string(t[0]) +
                              " is a g2o/TORO record in a native-format file (its first record "
                              "is native); a file holds one format"};
  }
  if (d && d != kDim) {
    throw LineError{line, std::string(t[0]) + " is a " + std::to_string(d) + "-D record in a " +
                              std::to_string(kDim) + "-D network"};
  }
  switch (tag) {
    case Tag::kVertexSe2:
    case Tag::kVertexSe3:
    case Tag::kVertex2:
    case Tag::kVertex3:
      vertex(t, line, tag);
      return;
    case Tag::kEdgeSe2:
    case Tag::kEdgeSe3:
    case Tag::kEdge2:
    case Tag::kEdge3:
      edge(t, line, tag);
      return;
    case Tag::kFix:
      if (t.size() < 2) throw LineError{line, "FIX needs at least one vertex id"};
      for (std::size_t i = 1; i < t.size(); ++i) {
        fixes_.push_back({std::to_string(parse_id(t[i], line)), line});
      }
      return;
    case Tag::kNativeFix:
      if (t.size() < 2) throw LineError{line, "fix needs at least one frame name"};
      for (std::size_t i = 1; i < t.size(); ++i) fixes_.push_back({std::string(t[i]), line});
      return;
    case Tag::kDimension:
      if (saw_dimension_ || t.size() != 2 || (t[1] != "2" && t[1] != "3")) {
        throw LineError{line, saw_dimension_ ? "dimension given twice"
                                             : "dimension must be 'dimension 2' or 'dimension 3'"};
      }
      if (t[1][0] - '0' != kDim) {
        throw LineError{line, "dimension " + std::string(t[1]) + " after records of dimension " +
                                  std::to_string(kDim)};
      }
      saw_dimension_ = true;
      return;
    case Tag::kAngles:
      if (t.size() != 2 || (t[1] != "degrees" && t[1] != "radians")) {
        throw LineError{line, "angles must be 'angles degrees' or 'angles radians'"};
      }
      degrees_ = t[1] == "degrees";
      return;
    case Tag::kFrame:
      native_frame(t, line);
      return;
    case Tag::kAt:
      native_at(t, line, graph::AtKind::kAt);
      return;
    case Tag::kSense:
      native_at(t, line, graph::AtKind::kSensing);
      return;
    case Tag::kSensePolar:
      native_polar(t, line);
      return;
    case Tag::kFov:
      native_fov(t, line);
      return;
    case Tag::kUnknown:
      ++out_.report.skipped_tags[std::string(t[0].substr(0, 64))];
      return;
  }
}

template <class Pose>
Expected<Loaded<Pose>> Parser<Pose>::run() {
  auto& rep = out_.report;
  rep.source = source_;
  rep.format = sniff_.format;
  rep.dimension = kDim;
  LineReader lines(text_);
  std::string_view line;
  std::vector<std::string_view> tok;
  // Room for every record, so the vectors never copy themselves while growing.
  const auto line_count = static_cast<int>(std::count(text_.begin(), text_.end(), '\n')) + 1;
  edges_.reserve(line_count);
  out_.network.reserve(line_count, 0);  // (the ATs: once their records are counted, below)
  by_id_.reserve(line_count);
  try {
    while (lines.next(line)) {
      split(line, tok);
      if (!tok.empty()) record(tok, lines.number());
    }
    rep.lines = lines.number();
    auto& net = out_.network;
    const bool defines_vertices = !sniff_.native && rep.vertex_records > 0;
    net.reserve(net.frame_count(), static_cast<int>(edges_.size()));
    std::vector<int> added_before;  // per index of edges_: ATs added before it
    added_before.reserve(edges_.size() + 1);
    for (auto& e : edges_) {
      added_before.push_back(net.at_count());
      graph::FrameId a, b;
      if (e.from_id >= 0) {
        if (defines_vertices) {
          const long long missing = !by_id_.count(e.from_id) ? e.from_id
                                    : !by_id_.count(e.to_id) ? e.to_id
                                                             : -1;
          if (missing >= 0) {
            try {
              throw LineError{e.line, "edge refers to vertex " + std::to_string(missing) +
                                          ", which no vertex line defines"};
            } catch (const LineError& err) {
              fail_or_skip(err);
              continue;
            }
          }
        }
        a = frame_of_id(e.from_id, e.line);
        b = frame_of_id(e.to_id, e.line);
      } else {
        a = net.frame_id(e.from);
        b = net.frame_id(e.to);
        while (by_vertex_.size() < static_cast<std::size_t>(net.frame_count()))
          by_vertex_.push_back(false);
      }
      auto added = net.add_at(e.name, a, b, e.at, e.noise, e.line);
      if (!added) {
        try {
          throw LineError{e.line, added.error().message};
        } catch (const LineError& err) {
          fail_or_skip(err);
        }
      } else {
        net.ats()[added.value()].kind = e.kind;
        net.ats()[added.value()].tag = std::move(e.tag);
      }
    }
    added_before.push_back(net.at_count());
    // Range-bearing sensings and fields of view refer to frames that ATs or frame records made:
    // a position-only sensing cannot bring a frame of its own (its heading would be unknown).
    for (auto& p : polars_) {
      auto a = net.find_frame(p.from), b = net.find_frame(p.to);
      if (!a || !b) {
        throw LineError{p.record.line, "sense_polar '" + p.record.name + "': frame '" +
                                           (a ? p.to : p.from) +
                                           "' is in no AT or frame record (a range-bearing "
                                           "sensing fixes no heading, so it cannot introduce a "
                                           "frame)"};
      }
      p.record.from = *a, p.record.to = *b;
      p.record.after_ats = added_before[p.after_edges];
      net.polar_sensings().push_back(std::move(p.record));
    }
    for (const auto& f : fovs_) {
      auto id = net.find_frame(f.frame);
      if (!id) throw LineError{f.line, "fov: no frame named " + quoted(f.frame)};
      net.frames()[*id].field_of_view = f.fov;
    }
    if (!bad_ats_.empty()) {
      const LineError& first = bad_ats_.front();
      if (bad_ats_.size() == 1) throw first;
      std::string msg = first.message + "; and " + std::to_string(bad_ats_.size() - 1) +
                        " more bad ATs, " + std::to_string(bad_ats_.size()) + " in all (lines";
      for (std::size_t k = 0; k < bad_ats_.size() && k < 10; ++k)
        msg += " " + std::to_string(bad_ats_[k].line);
      msg += bad_ats_.size() > 10 ? " ...)" : ")";
      msg += "; skip them with the skip-bad option (ReadOptions::skip_bad_ats)";
      throw LineError{first.line, msg};
    }
    for (const auto& [name, l] : fixes_) {
      auto f = net.find_frame(name);
      if (!f) throw LineError{l, "fixed frame " + quoted(name) + " is not in the network"};
      net.frames()[*f].fixed = true;
    }
    if (net.frame_count() == 0) {
      if (rep.lines == 0) throw LineError{1, "the file is empty"};
      int unknown = 0;
      for (const auto& [tag, count] : rep.skipped_tags) unknown += count;
      if (unknown > 0) {
        throw LineError{1, "no g2o, TORO or native records: " + std::to_string(unknown) +
                               " lines with unknown tags (the first is " +
                               quoted(rep.skipped_tags.begin()->first) + ")"};
      }
      throw LineError{rep.lines, "the file holds no frames or ATs (an empty network)"};
    }
  } catch (const LineError& e) {
    return Error{where(e.line) + e.message};
  }
  return std::move(out_);
}

}  // namespace

std::span<const graph::Word<Format>> words(Format) {
  static const graph::Word<Format> w[] = {
      {Format::kNative, "native"}, {Format::kG2o, "g2o"}, {Format::kToro, "toro"}};
  return {w, 3};
}

Expected<AnyNetwork> parse_network(std::string_view text, const std::string& source,
                                   const ReadOptions& options) {
  if (text.find('\0') != std::string_view::npos) {
    const auto nul = text.find('\0');
    const int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + nul, '\n'));
    return Error{source + ":" + std::to_string(line) +
                 ": binary data (a NUL byte): not a network file"};
  }
  const Sniff s = sniff(text);
  if (s.dimension == 3) {
    auto r = Parser<Pose3>(text, source, options, s).run();
    if (!r) return r.error();
    return AnyNetwork(std::move(r).value());
  }
  auto r = Parser<Pose2>(text, source, options, s).run();
  if (!r) return r.error();
  return AnyNetwork(std::move(r).value());
}

Expected<std::string> read_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return Error{path + ": " + std::strerror(errno)};
  if (S_ISDIR(st.st_mode)) return Error{path + ": is a directory"};
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open: " + std::strerror(errno)};
  std::string text;
  text.resize(static_cast<std::size_t>(st.st_size));
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  if (in.bad()) return Error{path + ": read error"};
  return text;
}

Expected<AnyNetwork> read_network(const std::string& path, const ReadOptions& options) {
  auto text = read_file(path);
  if (!text) return text.error();
  return parse_network(text.value(), path, options);
}

namespace {

// The network of `any` if it has Pose's dimension, else an Error naming the source.
template <class Pose>
Expected<Loaded<Pose>> of_dimension(Expected<AnyNetwork> any, const std::string& source) {
  if (!any) return any.error();
  if (auto* l = std::get_if<Loaded<Pose>>(&any.value())) return std::move(*l);
  constexpr int wanted = graph::Network<Pose>::kDimension;
  return Error{source + ": holds a " + std::to_string(5 - wanted) + "-D network, not the " +
               std::to_string(wanted) + "-D one asked for (read it as Pose" +
               std::to_string(5 - wanted) + ")"};
}

}  // namespace

template <class Pose>
Expected<Loaded<Pose>> parse_network(std::string_view text, const std::string& source,
                                     const ReadOptions& options) {
  return of_dimension<Pose>(parse_network(text, source, options), source);
}

template <class Pose>
Expected<Loaded<Pose>> read_network(const std::string& path, const ReadOptions& options) {
  return of_dimension<Pose>(read_network(path, options), path);
}

template Expected<Loaded<Pose2>> parse_network<Pose2>(std::string_view, const std::string&,
                                                      const ReadOptions&);
template Expected<Loaded<Pose3>> parse_network<Pose3>(std::string_view, const std::string&,
                                                      const ReadOptions&);
template Expected<Loaded<Pose2>> read_network<Pose2>(const std::string&, const ReadOptions&);
template Expected<Loaded<Pose3>> read_network<Pose3>(const std::string&, const ReadOptions&);

std::vector<std::string> read_notes(const ReadReport& rep) {
  std::vector<std::string> out;
  for (const auto& w : rep.warnings) out.push_back("warning: " + w);
  for (std::size_t k = 0; k < rep.skipped_ats.size() && k < 10; ++k) {
    out.push_back("skipped: " + rep.skipped_ats[k]);
  }
  if (rep.skipped_ats.size() > 10) {
    out.push_back("skipped " + std::to_string(rep.skipped_ats.size()) + " bad ATs in all (" +
                  std::to_string(rep.skipped_ats.size() - 10) + " more not listed)");
  }
  int unknown = 0;
  for (const auto& [tag, n] : rep.skipped_tags) unknown += n;
  if (unknown > 0) {
    out.push_back(rep.source + ": skipped " + std::to_string(unknown) + " records with unknown tags");
  }
  return out;
}

}  // namespace atnet::io
