#include "atnet/io/json.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>

#include "atnet/angle.hpp"

namespace atnet::io {

void Json::comma() {
  if (after_key_) {
    after_key_ = false;
    return;
  }
  if (!first_.empty()) {
    if (!first_.back()) out_ += ",";
    first_.back() = false;
  }
}
Json& Json::begin_object() {
  comma();
  out_ += "{";
  first_.push_back(true);
  return *this;
}
Json& Json::end_object() {
  out_ += "}";
  first_.pop_back();
  return *this;
}
Json& Json::begin_array() {
  comma();
  out_ += "[";
  first_.push_back(true);
  return *this;
}
Json& Json::end_array() {
  out_ += "]";
  first_.pop_back();
  return *this;
}
Json& Json::key(const std::string& k) {
  comma();
  write_string(k);
  out_ += ":";
  after_key_ = true;
  return *this;
}
Json& Json::value(const std::string& s) {
  comma();
  write_string(s);
  return *this;
}
namespace {

// The length of the well-formed UTF-8 sequence at s[i] (1 to 4), or 0 when it is not one
// (a stray continuation byte, an overlong form, a surrogate, past U+10FFFF, cut short).
std::size_t utf8_sequence(const std::string& s, std::size_t i) {
  const auto b = [&](std::size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = b(i);
  std::size_t n;
  unsigned lo = 0x80, hi = 0xBF;  // the second byte's range
  if (c < 0x80) return 1;
  if (c >= 0xC2 && c <= 0xDF) {
    n = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    n = 3;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    n = 4;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  if (b(i + 1) < lo || b(i + 1) > hi) return 0;
  for (std::size_t k = 2; k < n; ++k)
    if (b(i + k) < 0x80 || b(i + k) > 0xBF) return 0;
  return n;
}

}  // namespace

void Json::write_string(const std::string& s) {
  out_ += "\"";
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    switch (c) {
      case '"':
        out_ += "\\\"";
        break;
      case '\\':
        out_ += "\\\\";
        break;
      case '\n':
        out_ += "\\n";
        break;
      case '\t':
        out_ += "\\t";
        break;
      case '\r':
        out_ += "\\r";
        break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out_ += buf;
        } else if (c >= 0x80) {
          // JSON is UTF-8: a byte that does not begin a well-formed sequence (a file's Latin-1
          // name, a request's stray bytes) becomes U+FFFD, the replacement character.
          const std::size_t n = utf8_sequence(s, i);
          if (n == 0) {
            out_ += "\xEF\xBF\xBD";
            ++i;
          } else {
            out_.append(s, i, n);
            i += n;
          }
          continue;
        } else {
          out_ += static_cast<char>(c);
        }
    }
    ++i;
  }
  out_ += "\"";
}
Json& Json::value(double d) {
  comma();
  if (!std::isfinite(d)) {
    out_ += "null";
    return *this;
  }
  char buf[64];
  auto [p, ec] = std::to_chars(buf, buf + sizeof buf, d);
  out_.append(buf, p);
  return *this;
}
Json& Json::integer(const std::string& digits) {
  comma();
  out_ += digits;
  return *this;
}
Json& Json::value(bool b) {
  comma();
  out_ += b ? "true" : "false";
  return *this;
}
Json& Json::raw(const std::string& json) {
  comma();
  out_ += json;
  return *this;
}

Json& Json::null() {
  comma();
  out_ += "null";
  return *this;
}
Json& Json::numbers(const std::vector<double>& v) {
  begin_array();
  for (double d : v) value(d);
  return end_array();
}

Json& Json::rows(const Eigen::Ref<const Eigen::MatrixXd>& m) {
  begin_array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    begin_array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) value(m(r, c));
    end_array();
  }
  return end_array();
}

std::string fmt(double v, int precision) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", precision, v);
  return buf;
}

std::vector<double> mean_list(const Pose2& p, bool degrees) {
  return {p.x, p.y, degrees ? atnet::rad_to_deg(p.theta()) : p.theta()};
}
std::vector<double> mean_list(const Pose3& p, bool) {
  // q and −q are the same rotation: printed with w ≥ 0, so equal rotations print alike.
  const double s = p.q.w() < 0.0 ? -1.0 : 1.0;
  return {p.t.x(), p.t.y(), p.t.z(), s * p.q.x(), s * p.q.y(), s * p.q.z(), s * p.q.w()};
}

}  // namespace atnet::io
