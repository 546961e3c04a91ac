#include "atnet/graph/network/network.hpp"

#include <numeric>

namespace atnet::graph {

template <class Pose>
Expected<FrameId> Network<Pose>::add_frame(const std::string& name, std::optional<Pose> initial) {
  if (name.empty()) return Error{"frame name is empty"};
  if (frame_index_.count(name)) return Error{"duplicate frame '" + name + "'"};
  const FrameId id = frame_count();
  frames_.push_back({name, std::move(initial), false, std::nullopt});
  frame_index_.emplace(name, id);
  return id;
}

template <class Pose>
void Network<Pose>::truncate(int frames, int ats) {
  while (at_count() > ats) {
    auto it = at_index_.find(ats_.back().name);
    if (it != at_index_.end() && it->second == at_count() - 1) at_index_.erase(it);
    ats_.pop_back();
  }
  while (frame_count() > frames) {
    frame_index_.erase(frames_.back().name);
    frames_.pop_back();
  }
}

template <class Pose>
FrameId Network<Pose>::frame_id(const std::string& name) {
  if (auto f = find_frame(name)) return *f;
  return add_frame(name).value();
}

template <class Pose>
std::optional<FrameId> Network<Pose>::find_frame(const std::string& name) const {
  auto it = frame_index_.find(name);
  if (it == frame_index_.end()) return std::nullopt;
  return it->second;
}

template <class Pose>
Expected<FrameId> Network<Pose>::frame_named(const std::string& name) const {
  if (auto f = find_frame(name)) return *f;
  return Error{"no frame named '" + name + "'"};
}

namespace {

// The automatic name of AT `id` is "e<id>"; automatic names are not hashed (a log of 10⁵ edges
// needs none of them indexed), find_at recognises them by their form.
std::string auto_name(AtId id) { return "e" + std::to_string(id); }

std::optional<AtId> parse_auto_name(const std::string& name) {
  if (name.size() < 2 || name.size() > 11 || name[0] != 'e') return std::nullopt;
  long long v = 0;
  for (std::size_t i = 1; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return std::nullopt;
    v = v * 10 + (name[i] - '0');
  }
  if (name.size() > 2 && name[1] == '0') return std::nullopt;
  return static_cast<AtId>(v);
}

}  // namespace

template <class Pose>
Expected<AtId> Network<Pose>::add_at(const std::string& name_in, FrameId from, FrameId to,
                                     const ApproxTransform<Pose>& at,
                                     std::optional<FileNoise<Pose>> file_noise, int line) {
  if (from < 0 || from >= frame_count() || to < 0 || to >= frame_count()) {
    return Error{"AT refers to an unknown frame id"};
  }
  if (from == to) return Error{"self-loop: AT from frame '" + frames_[from].name + "' to itself"};
  const AtId id = at_count();
  if (name_in.empty()) {
    std::string name = auto_name(id);
    if (at_index_.count(name)) return Error{"duplicate AT name '" + name + "'"};
    ats_.push_back({std::move(name), from, to, at, std::move(file_noise), line, AtKind::kAt, {}});
    return id;
  }
  if (at_index_.count(name_in) || find_at(name_in)) {
    return Error{"duplicate AT name '" + name_in + "'"};
  }
  ats_.push_back({name_in, from, to, at, std::move(file_noise), line, AtKind::kAt, {}});
  at_index_.emplace(name_in, id);
  return id;
}

template <class Pose>
std::optional<AtId> Network<Pose>::find_at(const std::string& name) const {
  if (auto it = at_index_.find(name); it != at_index_.end()) return it->second;
  if (auto id = parse_auto_name(name); id && *id < at_count() && ats_[*id].name == name) return id;
  return std::nullopt;
}

template <class Pose>
std::vector<std::vector<AtId>> Network<Pose>::incidence() const {
  std::vector<std::vector<AtId>> inc(frames_.size());
  for (AtId e = 0; e < at_count(); ++e) {
    inc[ats_[e].from].push_back(e);
    inc[ats_[e].to].push_back(e);
  }
  return inc;
}

template <class Pose>
typename Network<Pose>::Components Network<Pose>::components() const {
  // Union-find with path halving.
  std::vector<int> parent(frames_.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& e : ats_) parent[find(e.from)] = find(e.to);
  Components c;
  c.of_frame.assign(frames_.size(), -1);
  std::vector<int> label(frames_.size(), -1);
  for (std::size_t f = 0; f < frames_.size(); ++f) {
    const int r = find(static_cast<int>(f));
    if (label[r] < 0) label[r] = c.count++;
    c.of_frame[f] = label[r];
  }
  return c;
}

template <class Pose>
bool Network<Pose>::connected(FrameId a, FrameId b) const {
  const auto c = components();
  return c.of_frame[a] == c.of_frame[b];
}

template <class Pose>
std::vector<FrameId> Network<Pose>::fixed_frames() const {
  std::vector<FrameId> v;
  for (FrameId f = 0; f < frame_count(); ++f)
    if (frames_[f].fixed) v.push_back(f);
  return v;
}

template class Network<Pose2>;
template class Network<Pose3>;

}  // namespace atnet::graph
