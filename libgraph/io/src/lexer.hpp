// Internal to libgraph/io: the readers' lexer — lines (CRLF, CR, comments after '#'), fields,
// numbers within the readers' bounds, ids, quaternions, the records' tags — and the number text
// the writers share; a problem at a line is a LineError, turned into an Error at the boundary.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "atnet/io/network_io.hpp"

namespace atnet::io::detail {

// A parse failure at a line; caught at the module's boundary and turned into an Error.
struct LineError {
  int line;
  std::string message;
};

inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

inline void split(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (i < n) {
    while (i < n && is_space(line[i])) ++i;
    if (i >= n) break;
    const std::size_t start = i;
    while (i < n && !is_space(line[i])) ++i;
    out.push_back(line.substr(start, i - start));
  }
}

// A number in its shortest round-trip form (1e+09), for messages and the writers.
inline std::string num(double v) {
  char buf[64];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, p);
}

inline std::string quoted(std::string_view s) {
  std::string q = "'";
  for (char c : s.substr(0, 40)) q += (c >= 32 && c < 127) ? c : '?';
  if (s.size() > 40) q += "...";
  return q + "'";
}

inline double parse_double(std::string_view tok, int line, const char* what) {
  double v = 0.0;
  const char* b = tok.data();
  const char* e = b + tok.size();
  if (!tok.empty() && *b == '+') ++b;  // from_chars does not take a leading '+'
  auto [p, ec] = std::from_chars(b, e, v);
  if (ec == std::errc::result_out_of_range) {
    // from_chars reports subnormals as out of range; strtod gives their value.
    std::string s(tok);
    errno = 0;
    char* end = nullptr;
    const double sv = std::strtod(s.c_str(), &end);
    if (end == s.c_str() + s.size() && std::isfinite(sv) && std::abs(sv) < 1.0) return sv;
    throw LineError{line, std::string(what) + " " + quoted(tok) + " is out of range"};
  }
  if (ec != std::errc() || p != e) {
    throw LineError{line, std::string(what) + ": bad number " + quoted(tok)};
  }
  if (!std::isfinite(v)) {
    throw LineError{line, std::string(what) + " " + quoted(tok) + " is not a finite number"};
  }
  return v;
}

// A number no larger in magnitude than `bound` (network_io.hpp's kMax* constants).
inline double parse_bounded(std::string_view tok, int line, const char* what, double bound) {
  const double v = parse_double(tok, line, what);
  if (std::abs(v) > bound) {
    throw LineError{line, std::string(what) + " " + quoted(tok) +
                              " is beyond the magnitude a log may hold (" + num(bound) + ")"};
  }
  return v;
}

inline long long parse_id(std::string_view tok, int line) {
  long long v = 0;
  auto [p, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (ec == std::errc::result_out_of_range || (ec == std::errc() && p == tok.data() + tok.size() &&
                                               (v < 0 || v > std::numeric_limits<int>::max()))) {
    throw LineError{line, "vertex id " + quoted(tok) + " is out of range (0 to 2147483647)"};
  }
  if (ec != std::errc() || p != tok.data() + tok.size()) {
    throw LineError{line, "bad vertex id " + quoted(tok) + " (needs a non-negative integer)"};
  }
  return v;
}

template <int N>
Eigen::Matrix<double, N, N> upper_triangle(const std::vector<std::string_view>& t, std::size_t at,
                                           int line, const char* what, double bound) {
  Eigen::Matrix<double, N, N> M;
  for (int i = 0; i < N; ++i)
    for (int j = i; j < N; ++j) M(i, j) = M(j, i) = parse_bounded(t[at++], line, what, bound);
  return M;
}

inline Eigen::Quaterniond parse_quaternion(const std::vector<std::string_view>& t, std::size_t at,
                                    int line) {
  const double qx = parse_double(t[at], line, "qx"), qy = parse_double(t[at + 1], line, "qy");
  const double qz = parse_double(t[at + 2], line, "qz"), qw = parse_double(t[at + 3], line, "qw");
  Eigen::Quaterniond q(qw, qx, qy, qz);
  const double n = q.norm();
  if (n == 0.0) throw LineError{line, "quaternion has zero norm"};
  if (std::abs(n - 1.0) > 1e-3) {
    std::ostringstream os;
    os << "quaternion has norm " << n << ", not 1 (tolerance 1e-3)";
    throw LineError{line, os.str()};
  }
  return q.normalized();
}

struct PendingAt {
  std::string name, from, to;
  int line;
};

enum class Tag {
  kUnknown,
  kVertexSe2,
  kEdgeSe2,
  kVertexSe3,
  kEdgeSe3,
  kFix,
  kVertex2,
  kEdge2,
  kVertex3,
  kEdge3,
  kDimension,
  kAngles,
  kFrame,
  kAt,
  kSense,
  kSensePolar,
  kFov,
  kNativeFix
};

inline Tag tag_of(std::string_view t, bool native) {
  if (t == "VERTEX_SE2") return Tag::kVertexSe2;
  if (t == "EDGE_SE2") return Tag::kEdgeSe2;
  if (t == "VERTEX_SE3:QUAT") return Tag::kVertexSe3;
  if (t == "EDGE_SE3:QUAT") return Tag::kEdgeSe3;
  if (t == "FIX") return Tag::kFix;
  if (t == "VERTEX2" || t == "VERTEX") return Tag::kVertex2;
  if (t == "EDGE2" || t == "EDGE") return Tag::kEdge2;
  if (t == "VERTEX3") return Tag::kVertex3;
  if (t == "EDGE3") return Tag::kEdge3;
  if (native) {
    if (t == "dimension") return Tag::kDimension;
    if (t == "angles") return Tag::kAngles;
    if (t == "frame") return Tag::kFrame;
    if (t == "at") return Tag::kAt;
    if (t == "sense") return Tag::kSense;
    if (t == "sense_polar") return Tag::kSensePolar;
    if (t == "fov") return Tag::kFov;
    if (t == "fix") return Tag::kNativeFix;
  }
  return Tag::kUnknown;
}

inline int dimension_of(Tag t) {
  switch (t) {
    case Tag::kVertexSe2:
    case Tag::kEdgeSe2:
    case Tag::kVertex2:
    case Tag::kEdge2:
      return 2;
    case Tag::kVertexSe3:
    case Tag::kEdgeSe3:
    case Tag::kVertex3:
    case Tag::kEdge3:
      return 3;
    default:
      return 0;
  }
}

// Iterates over the lines of a text: CRLF and CR line endings, comments after '#'.
class LineReader {
 public:
  explicit LineReader(std::string_view text) : text_(text) {}
  // Lines end at '\n'; a '\r' before it (Windows) or anywhere else counts as white space.
  bool next(std::string_view& line) {
    if (pos_ >= text_.size()) return false;
    const char* begin = text_.data() + pos_;
    const void* nl = std::memchr(begin, '\n', text_.size() - pos_);
    const std::size_t len = nl ? static_cast<const char*>(nl) - begin : text_.size() - pos_;
    line = std::string_view(begin, len);
    pos_ += len + (nl ? 1 : 0);
    ++number_;
    if (const void* hash = std::memchr(line.data(), '#', line.size())) {
      line = line.substr(0, static_cast<const char*>(hash) - line.data());
    }
    return true;
  }
  int number() const { return number_; }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;
  int number_ = 0;
};

}  // namespace atnet::io::detail
