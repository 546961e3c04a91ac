/// @file
/// @brief The same least-squares problem as estimate.hpp, built as a Ceres problem: the
/// independent cross-check (automatic derivatives instead of analytic ones, Ceres's own trust
/// region, SuiteSparse sparse normal Cholesky), selectable by the caller.
///
/// Residuals are g2o's errors (residual.hpp) whitened by the Cholesky factor of the same
/// information matrices, so Ceres's cost is ½χ². 2-D poses are (x, y, θ) blocks; 3-D poses are a
/// translation block and a quaternion block on Ceres's EigenQuaternionManifold. Reference frames
/// are held constant.
#pragma once

#include "atnet/expected.hpp"
#include "atnet/graph/batch/estimate.hpp"
#include "atnet/graph/network/network.hpp"

namespace atnet::ceres_backend {

/// Solves with Ceres (Levenberg-Marquardt). Honoured options: initialisation, reference,
/// max_iterations, relative_chi2_tolerance (Ceres's function tolerance), loss, loss_scale.
template <class Pose>
Expected<graph::Estimate<Pose>> estimate(const graph::Network<Pose>& network,
                                         const graph::EstimateOptions& options = {});

}  // namespace atnet::ceres_backend
