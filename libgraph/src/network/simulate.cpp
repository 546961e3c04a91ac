#include "atnet/graph/network/simulate.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <unordered_map>

#include "atnet/monte_carlo.hpp"
#include "atnet/so3.hpp"
#include "atnet/graph/batch/outliers.hpp"

namespace atnet::graph {

Expected<ManhattanWorld> manhattan_world(const ManhattanOptions& o) {
  if (o.poses < 1) return Error{"the simulated log needs at least one pose"};
  if (!(o.loop_closure_probability >= 0 && o.loop_closure_probability <= 1))
    return Error{"the loop-closure probability must be in [0, 1]"};
  if (!(o.sigma.array() > 0).all() || !o.sigma.allFinite())
    return Error{"the standard deviations must be positive"};
  const int n = o.poses;
  Rng rng(o.seed);
  const Eigen::Matrix3d C = o.sigma.cwiseAbs2().asDiagonal();
  // The true path on the grid.
  std::vector<Pose2> truth;
  truth.reserve(n);
  truth.emplace_back(0, 0, 0);
  int gx = 0, gy = 0, dir = 0;
  const int dx[4] = {1, 0, -1, 0}, dy[4] = {0, 1, 0, -1};
  std::vector<std::pair<int, int>> cells = {{0, 0}};
  cells.reserve(n);
  for (int k = 1; k < n; ++k) {
    const double u = rng.uniform();
    if (u < 0.15)
      dir = (dir + 1) % 4;
    else if (u < 0.30)
      dir = (dir + 3) % 4;
    gx += dx[dir];
    gy += dy[dir];
    truth.emplace_back(gx, gy, dir * std::numbers::pi / 2);
    cells.push_back({gx, gy});
  }
  ManhattanWorld w;
  w.network.reserve(n, 2 * n);
  w.truth.reserve(n, 2 * n);
  for (int k = 0; k < n; ++k) {
    w.network.add_frame(std::to_string(k));
    w.truth.add_frame(std::to_string(k), truth[k]);
  }
  w.network.frames()[0].fixed = w.truth.frames()[0].fixed = true;
  auto add = [&](int i, int j) {
    const Pose2 rel = between(truth[i], truth[j]);
    AT2 z{rel, C};
    z.mean = AtSampler<Pose2>(z).draw(rng);
    w.network.add_at("", i, j, z).value();
    w.truth.add_at("", i, j, AT2{rel, C}).value();
  };
  for (int k = 1; k < n; ++k) add(k - 1, k);
  std::unordered_map<long long, int> last_visit;
  last_visit.reserve(n);
  for (int k = 0; k < n; ++k) {
    const long long key =
        (static_cast<long long>(cells[k].first) << 32) ^ static_cast<unsigned>(cells[k].second);
    auto it = last_visit.find(key);
    if (it != last_visit.end() && k - it->second > 10 && rng.uniform() < o.loop_closure_probability) {
      add(it->second, k);
      ++w.loop_closures;
    }
    last_visit[key] = k;
  }
  // Dead reckoning for the initial poses.
  Pose2 p = truth[0];
  w.network.frames()[0].initial = p;
  for (int k = 1; k < n; ++k) {
    p = compose(p, w.network.at(k - 1).at.mean);
    w.network.frames()[k].initial = p;
  }
  return w;
}

namespace {

// A relation drawn at random: translation uniform in [−a, a]^d, rotation uniform.
Pose2 random_relation(Rng& rng, double a, const Pose2*) {
  return Pose2(a * (2 * rng.uniform() - 1), a * (2 * rng.uniform() - 1),
               std::numbers::pi * (2 * rng.uniform() - 1));
}
Pose3 random_relation(Rng& rng, double a, const Pose3*) {
  const Eigen::Vector3d t(a * (2 * rng.uniform() - 1), a * (2 * rng.uniform() - 1),
                          a * (2 * rng.uniform() - 1));
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());  // uniform on S³
  return Pose3(t, q.normalized());
}

// An offset of 1–5 m in a random direction (rotation within ±0.1 rad of the identity).
Pose2 local_offset(Rng& rng, const Pose2*) {
  const double r = 1 + 4 * rng.uniform(), a = 2 * std::numbers::pi * rng.uniform();
  return Pose2(r * std::cos(a), r * std::sin(a), 0.1 * (2 * rng.uniform() - 1));
}
Pose3 local_offset(Rng& rng, const Pose3*) {
  Eigen::Vector3d d(rng.normal(), rng.normal(), rng.normal());
  d *= (1 + 4 * rng.uniform()) / d.norm();
  const Eigen::Vector3d phi(0.1 * (2 * rng.uniform() - 1), 0.1 * (2 * rng.uniform() - 1),
                            0.1 * (2 * rng.uniform() - 1));
  return Pose3(d, atnet::so3::exp(phi));
}

}  // namespace

template <class Pose>
Expected<CorruptedNetwork<Pose>> add_false_closures(const Network<Pose>& net,
                                                    const FalseClosureOptions& o) {
  if (!(o.fraction >= 0 && o.fraction <= 1)) return Error{"the fraction must be in [0, 1]"};
  if (o.group_size < 1) return Error{"the group size must be at least 1"};
  if (!(o.extent > 0)) return Error{"the extent must be positive"};
  const int frames = net.frame_count();
  if (frames < 4) return Error{"false loop closures need a network of at least 4 frames"};
  std::vector<AtId> closures;
  for (AtId k = 0; k < net.at_count(); ++k)
    if (!is_odometry(net, k)) closures.push_back(k);
  const int count =
      o.fraction > 0 ? std::max(1, static_cast<int>(std::lround(o.fraction * closures.size()))) : 0;
  // Poses to take local relations from: the file's, else composed along the odometry.
  std::vector<Pose> pose(frames);
  for (FrameId f = 0; f < frames; ++f) {
    if (net.frame(f).initial) pose[f] = *net.frame(f).initial;
  }
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    if (e.to == e.from + 1 && !net.frame(e.to).initial) pose[e.to] = compose(pose[e.from], e.at.mean);
  }
  // The false ATs first as (frames, relation, model AT), then merged into the log in time order:
  // each right after the first AT that reaches the later of its frames, as a front-end would
  // have made it.
  struct Planted {
    FrameId i, j;
    Pose mean;
    AtId model;
  };
  std::vector<Planted> planted;
  Rng rng(o.seed);
  auto pick = [&](int n) { return std::min(n - 1, static_cast<int>(rng.uniform() * n)); };
  auto add = [&](FrameId i, FrameId j, const Pose& mean) {
    const AtId model = closures.empty() ? pick(net.at_count())
                                        : closures[pick(static_cast<int>(closures.size()))];
    planted.push_back({i, j, mean, model});
  };
  const Pose* tag = nullptr;
  int attempts = 0;
  while (static_cast<int>(planted.size()) < count && ++attempts < 100 * (count + 10)) {
    switch (o.kind) {
      case FalseClosureKind::kRandom: {
        const FrameId i = pick(frames), j = pick(frames);
        if (std::abs(i - j) > 1) add(i, j, random_relation(rng, o.extent, tag));
        break;
      }
      case FalseClosureKind::kLocal: {
        const FrameId i = pick(frames), j = i + 2 + pick(19);
        if (j < frames) add(i, j, compose(between(pose[i], pose[j]), local_offset(rng, tag)));
        break;
      }
      case FalseClosureKind::kGrouped: {
        const int g = std::min(o.group_size, count - static_cast<int>(planted.size()));
        const FrameId i = pick(frames), j = pick(frames);
        if (std::abs(i - j) <= g + 1 || std::max(i, j) + g > frames) break;
        const Pose m = random_relation(rng, o.extent, tag);
        for (int k = 0; k < g; ++k) add(i + k, j + k, m);
        break;
      }
    }
  }
  if (static_cast<int>(planted.size()) < count)
    return Error{"could not place " + std::to_string(count) + " false loop closures"};
  // Where each frame enters the log: after the first AT that touches it.
  std::vector<AtId> enters(frames, -1);
  for (AtId k = 0; k < net.at_count(); ++k)
    for (FrameId f : {net.at(k).from, net.at(k).to})
      if (enters[f] < 0) enters[f] = k;
  std::vector<std::vector<int>> after(net.at_count() + 1);
  for (int p = 0; p < static_cast<int>(planted.size()); ++p) {
    const AtId k = std::max(enters[planted[p].i], enters[planted[p].j]);
    after[k < 0 ? net.at_count() : k].push_back(p);
  }
  CorruptedNetwork<Pose> out;
  out.network = subnetwork(net, std::vector<char>(net.at_count(), 0));  // the frames
  out.network.reserve(frames, net.at_count() + count);
  // A false AT's name: "false<k>", or with a further suffix where the network has that name.
  auto name_of = [&](int p) {
    std::string name = "false" + std::to_string(p);
    while (net.find_at(name)) name += "'";
    return name;
  };
  auto put = [&](int p) -> Status {
    const auto& m = net.at(planted[p].model);
    auto id = out.network.add_at(name_of(p), planted[p].i, planted[p].j,
                                 ApproxTransform<Pose>{planted[p].mean, m.at.cov}, m.file_noise);
    if (!id) return Error{"planting a false loop closure: " + id.error().message};
    out.false_ats.push_back(id.value());
    return {};
  };
  for (AtId k = 0; k < net.at_count(); ++k) {
    const auto& e = net.at(k);
    auto id = out.network.add_at(e.name, e.from, e.to, e.at, e.file_noise, e.line);
    if (!id) return Error{"copying AT '" + e.name + "': " + id.error().message};
    out.network.ats().back().kind = e.kind;
    out.network.ats().back().tag = e.tag;
    for (int p : after[k])
      if (Status s = put(p); !s) return Error{s.message()};
  }
  for (int p : after[net.at_count()])
    if (Status s = put(p); !s) return Error{s.message()};
  // The range-bearing sensings keep their place in the log: after as many original ATs.
  std::vector<int> inserted_before(net.at_count() + 1, 0);
  for (AtId k = 0; k < net.at_count(); ++k)
    inserted_before[k + 1] = inserted_before[k] + static_cast<int>(after[k].size());
  out.network.polar_sensings() = net.polar_sensings();
  for (auto& p : out.network.polar_sensings()) {
    const int a = std::clamp(p.after_ats, 0, net.at_count());
    p.after_ats = a + inserted_before[a];
  }
  return out;
}

template Expected<CorruptedNetwork<Pose2>> add_false_closures(const Network<Pose2>&,
                                                              const FalseClosureOptions&);
template Expected<CorruptedNetwork<Pose3>> add_false_closures(const Network<Pose3>&,
                                                              const FalseClosureOptions&);

}  // namespace atnet::graph
