#include "atnet/graph/network.hpp"

#include <numeric>

namespace at::graph {

template <class Pose>
Expected<FrameId> Network<Pose>::add_frame(const std::string& name, std::optional<Pose> initial) {
  if (name.empty()) return Error{"frame name is empty"};
  if (frame_index_.count(name)) return Error{"duplicate frame '" + name + "'"};
  const FrameId id = frame_count();
  frames_.push_back({name, std::move(initial), false});
  frame_index_.emplace(name, id);
  return id;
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
Expected<AtId> Network<Pose>::add_at(const std::string& name_in, FrameId from, FrameId to,
                                     const ApproxTransform<Pose>& at,
                                     std::optional<FileNoise<Pose>> file_noise, int line) {
  if (from < 0 || from >= frame_count() || to < 0 || to >= frame_count()) {
    return Error{"AT refers to an unknown frame id"};
  }
  if (from == to) return Error{"self-loop: AT from frame '" + frames_[from].name + "' to itself"};
  const AtId id = at_count();
  std::string name = name_in.empty() ? "e" + std::to_string(id) : name_in;
  if (at_index_.count(name)) return Error{"duplicate AT name '" + name + "'"};
  ats_.push_back({name, from, to, at, std::move(file_noise), line});
  at_index_.emplace(std::move(name), id);
  return id;
}

template <class Pose>
std::optional<AtId> Network<Pose>::find_at(const std::string& name) const {
  auto it = at_index_.find(name);
  if (it == at_index_.end()) return std::nullopt;
  return it->second;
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

}  // namespace at::graph
