// The recursive estimator's public operations: the map's start, one AT or polar sensing at a
// time (checkpointed: a step that fails leaves the map as it was), the estimate, the relative AT
// and joint marginal of any frames, the final re-linearisation. The engine is
// recursive_engine.hpp, the measurement models recursive_models.hpp, the sensing procedure
// sensing_procedure.cpp, log replay replay.cpp.
#include "atnet/graph/recursive/recursive.hpp"

#include "recursive/recursive_engine.hpp"

namespace atnet::graph {

using Eigen::MatrixXd;
using Eigen::VectorXd;

template <class Pose>
RecursiveEstimator<Pose>::RecursiveEstimator(RecursiveOptions options)
    : impl_(std::make_unique<Impl>()) {
  impl_->o = options;
}
template <class Pose>
RecursiveEstimator<Pose>::RecursiveEstimator(RecursiveEstimator&&) noexcept = default;
template <class Pose>
RecursiveEstimator<Pose>& RecursiveEstimator<Pose>::operator=(RecursiveEstimator&&) noexcept =
    default;
template <class Pose>
RecursiveEstimator<Pose>::~RecursiveEstimator() = default;

template <class Pose>
Expected<FrameId> RecursiveEstimator<Pose>::start(const std::string& reference, const Pose& pose) {
  Impl& m = *impl_;
  if (!is_finite(pose)) return Error{"the reference pose is not finite"};
  if (m.ref >= 0)
    return Error{"the map is already started (reference '" + m.net.frame(m.ref).name + "')"};
  auto f = m.net.add_frame(reference, pose);
  if (!f) return f.error();
  m.net.frames()[f.value()].fixed = true;
  m.ref = f.value();
  m.block.push_back(-1);
  m.x0.push_back(pose);
  return m.ref;
}

template <class Pose>
Expected<StepReport> RecursiveEstimator<Pose>::add(const std::string& name, const std::string& from,
                                                   const std::string& to,
                                                   const ApproxTransform<Pose>& at,
                                                   const std::optional<FileNoise<Pose>>& noise) {
  Impl& m = *impl_;
  if (m.ref < 0) return Error{"the map has no reference frame yet (start() first)"};
  if (from == to) return Error{"AT '" + name + "' relates frame '" + from + "' to itself"};
  if (Status s = check_covariance(at.cov); !s) {
    return Error{"AT '" + name + "' (" + from + " -> " + to + "): " + s.message()};
  }
  if (!is_finite(at.mean)) {
    return Error{"AT '" + name + "' (" + from + " -> " + to +
                 "): the mean is not finite (or its quaternion is not unit)"};
  }
  const auto fi = m.net.find_frame(from), fj = m.net.find_frame(to);
  if (!fi && !fj) {
    return Error{"AT '" + name + "' relates two frames not in the map yet ('" + from + "', '" + to +
                 "'): the recursive estimator needs ATs in an order that reaches each "
                 "frame from a known one"};
  }
  Edge<Pose> edge;
  edge.name = name;
  edge.at = at;
  edge.file_noise = noise;
  const detail::EdgeWeight<Pose> w = detail::edge_weight(edge);
  const int mode = w.rotation_exact ? 1 : 0;
  if (m.mode >= 0 && mode != m.mode) {
    return Error{m.mode == 1 ? "AT '" + name + "' (" + from + " -> " + to +
                                   ") has angular error, but the map has none so far: a map is "
                                   "either without angular error (linear) or with it throughout"
                             : "AT '" + name + "' (" + from + " -> " + to +
                                   ") has an exactly known rotation, but the map has angular "
                                   "error: its information would be infinite"};
  }
  if (mode == 0 && !w.regular) {
    return Error{"AT '" + name + "' (" + from + " -> " + to +
                 ") has a singular covariance: the recursive estimator needs a positive-definite "
                 "one (or exactly known rotations throughout)"};
  }
  if (mode == 1) {
    if (Status s = detail::translation_weighable(edge, from, to); !s) return Error{s.message()};
  }
  // A loop between known frames exists only once the map has a mode, and then it is `mode`.
  if (fi && fj && mode == 1) {  // the loop must close exactly in rotation
    if (Status s = detail::check_exact_rotation_loop("AT '" + name + "' (" + from + " -> " + to + ")",
                                                     m.current(*fi), m.current(*fj), at.mean);
        !s) {
      return Error{s.message()};
    }
  }
  // From here on the map changes: any failure puts it back as it was.
  m.begin_step();
  if (m.mode < 0) {
    m.mode = mode;
    m.bs = mode == 1 ? Impl::kT : Impl::B;
  }
  detail::Factor<Pose> f;
  f.z = at.mean;
  f.W = mode == 1 ? MatrixXd(detail::translation_information_of(edge, w)) : MatrixXd(w.information);
  f.U = detail::lower_cholesky(f.W);
  StepReport rep;
  if (fi && fj) {
    f.i = *fi;
    f.j = *fj;
    m.factors.push_back(f);
    if (Status s = m.measurement(m.factors.back()); !s) return m.roll_back(s.message());
    rep.kind = StepKind::kMeasurement;
    ++m.stats.measurements;
  } else {
    const bool new_to = !fj.has_value();
    auto nf = m.net.add_frame(new_to ? to : from);
    if (!nf) return m.roll_back(nf.error().message);
    const FrameId n = nf.value();
    f.i = new_to ? *fi : n;
    f.j = new_to ? n : *fj;
    m.block.push_back(-1);
    m.x0.push_back(new_to ? compose(m.current(*fi), at.mean)
                          : compose(m.current(*fj), inverse(at.mean)));
    if (!m.chol) {
      if (Status s = m.refactor(); !s) return m.roll_back(s.message());
    }
    m.factors.push_back(f);
    if (Status s = m.add_frame_through(m.factors.back(), n); !s) return m.roll_back(s.message());
    rep.kind = StepKind::kMotion;
    rep.frame = n;
    ++m.stats.motions;
  }
  auto added = m.net.add_at(name, m.factors.back().i, m.factors.back().j, at, noise);
  if (!added) {  // a duplicate name: keep the AT under a unique one
    (void)m.net.add_at(name + "#" + std::to_string(m.net.at_count()), m.factors.back().i,
                       m.factors.back().j, at, noise);
  }
  if (Status s = m.settle(rep); !s) return m.roll_back(s.message());
  m.commit();
  return rep;
}

template <class Pose>
const Network<Pose>& RecursiveEstimator<Pose>::network() const {
  return impl_->net;
}
template <class Pose>
void RecursiveEstimator<Pose>::reserve(int frames, int ats) {
  Impl& m = *impl_;
  m.net.reserve(frames, ats);
  m.block.reserve(static_cast<std::size_t>(frames));
  m.x0.reserve(static_cast<std::size_t>(frames));
}
template <class Pose>
bool RecursiveEstimator<Pose>::started() const {
  return impl_->ref >= 0;
}
template <class Pose>
bool RecursiveEstimator<Pose>::linear() const {
  return impl_->linear();
}
template <class Pose>
FrameId RecursiveEstimator<Pose>::reference() const {
  return impl_->ref;
}
template <class Pose>
Pose RecursiveEstimator<Pose>::pose(FrameId f) const {
  return impl_->current(f);
}
template <class Pose>
std::vector<Pose> RecursiveEstimator<Pose>::poses() const {
  impl_->ensure_delta();
  std::vector<Pose> out(impl_->net.frame_count());
  for (FrameId f = 0; f < impl_->net.frame_count(); ++f) out[f] = impl_->current(f);
  return out;
}
template <class Pose>
Expected<ApproxTransform<Pose>> RecursiveEstimator<Pose>::relative(FrameId a, FrameId b) const {
  if (Status s = impl_->check_frame(a); !s) return Error{s.message()};
  if (Status s = impl_->check_frame(b); !s) return Error{s.message()};
  // (A map whose information matrix has lost positive definiteness along the frames' paths —
  // an AT whose information is near-singular — has no covariance there: an Error, not NaN.)
  const auto& net = impl_->net;
  return finite_or_error(impl_->relative(a, b), "forming the AT of '" + net.frame(b).name +
                                                    "' relative to '" + net.frame(a).name + "'");
}
template <class Pose>
Expected<Eigen::MatrixXd> RecursiveEstimator<Pose>::joint_marginal(
    std::span<const FrameId> frames) const {
  for (FrameId f : frames)
    if (Status s = impl_->check_frame(f); !s) return Error{s.message()};
  Eigen::MatrixXd S = impl_->joint_covariance(std::vector<FrameId>(frames.begin(), frames.end()));
  if (!S.allFinite()) {
    return Error{"the joint covariance of the frames is not finite (the map's information matrix "
                 "is not positive definite along their paths)"};
  }
  return S;
}

template <class Pose>
Expected<StepReport> RecursiveEstimator<Pose>::add_polar(FrameId from, FrameId to,
                                                         const PolarSensing& sensing) {
  Impl& m = *impl_;
  if (Status s = m.check_frame(from); !s) return Error{s.message()};
  if (Status s = m.check_frame(to); !s) return Error{s.message()};
  if (from == to) return Error{"a polar sensing relates two different frames"};
  if (m.linear()) return Error{detail::kPolarInLinearMap};
  if (Status s = detail::check_polar_sensing<Pose>(sensing); !s) return Error{s.message()};
  detail::Factor<Pose> f;
  f.polar = true;
  f.i = from;
  f.j = to;
  f.p = sensing.z;
  f.W = sensing.cov.inverse();
  f.U = detail::lower_cholesky(f.W);
  // From here on the map changes: any failure puts it back as it was.
  m.begin_step();
  m.factors.push_back(f);
  StepReport rep;
  rep.kind = StepKind::kMeasurement;
  if (Status s = m.measurement(m.factors.back()); !s) return m.roll_back(s.message());
  if (Status s = m.settle(rep); !s) return m.roll_back(s.message());
  m.commit();
  ++m.stats.measurements;
  return rep;
}

template <class Pose>
void RecursiveEstimator<Pose>::count_rejected() {
  ++impl_->stats.rejected;
}

template <class Pose>
int RecursiveEstimator<Pose>::next_sensing() {
  return ++impl_->sensings;
}

template <class Pose>
double RecursiveEstimator<Pose>::chi2() const {
  return impl_->chi2();
}

template <class Pose>
Expected<int> RecursiveEstimator<Pose>::relinearise(int max_iterations, double tolerance) {
  Impl& m = *impl_;
  m.relinearised_to_limit = 0;
  m.cancel_aside();  // (its work is redone here, to convergence)
  if (!m.chol || m.linear()) return 0;
  double prev = m.chi2();
  int it = 0;
  while (it < max_iterations) {
    if (Status s = m.relinearise_once(); !s) return Error{s.message()};
    ++it;
    const double now = m.chi2();
    const bool small = m.largest_step() < 1e-10;
    if (small || std::abs(prev - now) <= tolerance * std::max(prev, 1e-300)) return it;
    prev = now;
  }
  m.relinearised_to_limit = it;  // (estimate() says so)
  return it;
}

template <class Pose>
Estimate<Pose> RecursiveEstimator<Pose>::estimate() const {
  Estimate<Pose> e;
  e.poses = poses();
  if (impl_->ref >= 0) e.reference = {impl_->ref};
  e.chi2_final = chi2();
  e.chi2_initial = e.chi2_final;
  e.iterations = impl_->stats.relinearisations;
  e.reason = impl_->linear() ? StopReason::kLinear : StopReason::kConverged;
  e.message = "recursive: " + std::to_string(impl_->factors.size()) + " updates, " +
              std::to_string(impl_->stats.relinearisations) + " re-linearisations";
  if (const int n = impl_->relinearised_to_limit; n > 0) {
    e.reason = StopReason::kIterationLimit;
    e.iterations = n;
    e.message += "; the last relinearise() stopped at its limit of " + std::to_string(n) +
                 " without converging";
  }
  return e;
}

template <class Pose>
RecursiveStatistics RecursiveEstimator<Pose>::statistics() const {
  RecursiveStatistics s = impl_->stats;
  s.factor_nonzeros = impl_->chol ? impl_->factor_nonzeros() : 0.0;
  return s;
}

#define AT_INSTANTIATE(Pose) template class RecursiveEstimator<Pose>;
AT_INSTANTIATE(Pose2)
AT_INSTANTIATE(Pose3)
#undef AT_INSTANTIATE

}  // namespace atnet::graph
