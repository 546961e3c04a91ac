// Writing networks (network_io.hpp): the three formats' records from a network, every number to
// full double precision, and a file replaced atomically.
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>

#include "atnet/covariance.hpp"
#include "atnet/graph/network/noise.hpp"
#include "atnet/io/network_io.hpp"
#include "atnet/rpy.hpp"
#include "lexer.hpp"

namespace atnet::io {
namespace {

using graph::FileNoise;
using graph::Network;
using graph::NoiseModel;
using detail::num;

bool is_integer_name(const std::string& s) {
  if (s.empty() || s.size() > 10) return false;
  for (char c : s)
    if (c < '0' || c > '9') return false;
  return std::stoll(s) <= std::numeric_limits<int>::max() && (s == "0" || s[0] != '0');
}

template <class Pose>
void append_pose(std::string& o, const Pose& p, bool rpy) {
  if constexpr (Pose::kDof == 3) {
    (void)rpy;
    o += num(p.x) + " " + num(p.y) + " " + num(p.theta());
  } else {
    o += num(p.t.x()) + " " + num(p.t.y()) + " " + num(p.t.z());
    if (rpy) {
      const Eigen::Vector3d a = rpy_from_quaternion(p.q);
      o += " " + num(a(0)) + " " + num(a(1)) + " " + num(a(2));
    } else {
      o += " " + num(p.q.x()) + " " + num(p.q.y()) + " " + num(p.q.z()) + " " + num(p.q.w());
    }
  }
}

template <class M>
void append_upper(std::string& o, const M& m) {
  for (int i = 0; i < m.rows(); ++i)
    for (int j = i; j < m.cols(); ++j) o += " " + num(m(i, j));
}

}  // namespace

template <class Pose>
Expected<std::string> write_network(const graph::Network<Pose>& net, Format format) {
  constexpr bool k2 = Pose::kDof == 3;
  std::string o;
  o.reserve(static_cast<std::size_t>(net.at_count()) * 160 +
            static_cast<std::size_t>(net.frame_count()) * 60);
  if (format == Format::kNative) {
    o += "# atnet network\n";
    o += k2 ? "dimension 2\n" : "dimension 3\n";
    for (const auto& f : net.frames()) {
      o += "frame " + f.name;
      if (f.initial) {
        o += " ";
        append_pose(o, *f.initial, false);
      }
      o += "\n";
    }
    for (const auto& f : net.frames())
      if (f.fixed) o += "fix " + f.name + "\n";
    for (const auto& f : net.frames()) {
      if (!f.field_of_view) continue;
      const FieldOfView& v = *f.field_of_view;
      o += "fov " + f.name + " " + num(v.half_angle) + " " + num(v.max_range) + " " +
           num(v.min_range) + "\n";
    }
    const auto& polar = net.polar_sensings();
    std::size_t next_polar = 0;
    auto write_polar_until = [&](int ats) {
      for (; next_polar < polar.size() && polar[next_polar].after_ats <= ats; ++next_polar) {
        const auto& p = polar[next_polar];
        o += "sense_polar " + p.name + " " + net.frame(p.from).name + " " + net.frame(p.to).name;
        for (int i = 0; i < p.z.size(); ++i) o += " " + num(p.z(i));
        o += " cov";
        for (int i = 0; i < p.cov.rows(); ++i)
          for (int j = i; j < p.cov.cols(); ++j) o += " " + num(p.cov(i, j));
        o += "\n";
      }
    };
    for (int k = 0; k < net.at_count(); ++k) {
      write_polar_until(k);
      const auto& e = net.at(k);
      o += (e.kind == graph::AtKind::kSensing ? "sense " : "at ") + e.name + " " +
           net.frame(e.from).name + " " + net.frame(e.to).name + " ";
      append_pose(o, e.at.mean, false);
      o += " cov";
      append_upper(o, e.at.cov);
      o += "\n";
    }
    write_polar_until(net.at_count());
    return o;
  }
  for (const auto& f : net.frames()) {
    if (!is_integer_name(f.name)) {
      return Error{"frame '" + f.name + "' has no integer id; " + graph::word(format) +
                   " files need integer ids"};
    }
  }
  const bool toro = format == Format::kToro;
  const NoiseModel model = (toro && !k2) ? NoiseModel::kToroRpy : NoiseModel::kG2oLocal;
  const char* vtag =
      k2 ? (toro ? "VERTEX2 " : "VERTEX_SE2 ") : (toro ? "VERTEX3 " : "VERTEX_SE3:QUAT ");
  const char* etag = k2 ? (toro ? "EDGE2 " : "EDGE_SE2 ") : (toro ? "EDGE3 " : "EDGE_SE3:QUAT ");
  for (const auto& f : net.frames()) {
    if (!f.initial) continue;
    o += vtag + f.name + " ";
    append_pose(o, *f.initial, toro);
    o += "\n";
  }
  for (const auto& e : net.ats()) {
    typename Pose::Covariance info;
    if (e.file_noise && e.file_noise->model == model) {
      info = e.file_noise->information;
    } else {
      auto i = graph::information_from_covariance(e.at.mean, e.at.cov, model);
      if (!i) return Error{"AT '" + e.name + "': " + i.error().message};
      info = i.value();
    }
    o += etag + net.frame(e.from).name + " " + net.frame(e.to).name + " ";
    append_pose(o, e.at.mean, toro);
    if constexpr (k2) {
      if (toro) {
        o += " " + num(info(0, 0)) + " " + num(info(0, 1)) + " " + num(info(1, 1)) + " " +
             num(info(2, 2)) + " " + num(info(0, 2)) + " " + num(info(1, 2));
      } else {
        append_upper(o, info);
      }
    } else {
      append_upper(o, info);
    }
    o += "\n";
  }
  if (!toro) {
    bool any = false;
    for (const auto& f : net.frames()) {
      if (!f.fixed) continue;
      o += any ? " " : "FIX ";
      o += f.name;
      any = true;
    }
    if (any) o += "\n";
  }
  return o;
}

template Expected<std::string> write_network(const graph::Network<Pose2>&, Format);
template Expected<std::string> write_network(const graph::Network<Pose3>&, Format);

Status write_file_atomic(const std::string& path, std::string_view content, bool overwrite) {
  struct stat st {};
  if (!overwrite && ::stat(path.c_str(), &st) == 0) {
    return Error{path + ": exists; refusing to overwrite it"};
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) return Error{path + ": cannot write: " + std::strerror(errno)};
  const bool wrote = std::fwrite(content.data(), 1, content.size(), f) == content.size();
  const bool flushed = std::fflush(f) == 0 && ::fsync(fileno(f)) == 0;
  const bool closed = std::fclose(f) == 0;
  if (!wrote || !flushed || !closed) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Error{path + ": write failed: " + why};
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    std::remove(tmp.c_str());
    return Error{path + ": cannot rename into place: " + why};
  }
  return {};
}

}  // namespace atnet::io
