/// @file
/// @brief The umbrella header: every public header — the AT algebra, networks of ATs, the
/// estimators, uncertainty (marginals, calibration, trust, Monte Carlo), the readers and writers,
/// and the tools' tasks (the solve request, a file solved as `atnet solve` solves it, the answers' JSON).
///
/// `#include <atnet/atnet.hpp>` and link `atnet::atnet`. Everything is in namespace `atnet`
/// (`atnet::Pose2`, `atnet::compound`, `atnet::graph::estimate`, `atnet::io::read_network`,
/// `atnet::tasks::solve_file`).
/// The Ceres cross-check backend is separate: `<atnet/ceres/ceres_backend.hpp>`.
#pragma once

#include <atnet/angle.hpp>
#include <atnet/approx_transform.hpp>
#include <atnet/covariance.hpp>
#include <atnet/expected.hpp>
#include <atnet/first_order_test.hpp>
#include <atnet/gaussian.hpp>
#include <atnet/monte_carlo.hpp>
#include <atnet/polar.hpp>
#include <atnet/pose2.hpp>
#include <atnet/pose3.hpp>
#include <atnet/rpy.hpp>
#include <atnet/sensing.hpp>
#include <atnet/so3.hpp>
#include <atnet/top_view.hpp>
#include <atnet/unscented.hpp>
#include <atnet/version.hpp>

#include <atnet/graph/uncertainty/calibrate.hpp>
#include <atnet/graph/chain.hpp>
#include <atnet/graph/compare.hpp>
#include <atnet/graph/batch/certify.hpp>
#include <atnet/graph/batch/estimate.hpp>
#include <atnet/graph/uncertainty/marginals.hpp>
#include <atnet/graph/network/network.hpp>
#include <atnet/graph/uncertainty/network_monte_carlo.hpp>
#include <atnet/graph/network/noise.hpp>
#include <atnet/graph/options.hpp>
#include <atnet/graph/batch/outliers.hpp>
#include <atnet/graph/query.hpp>
#include <atnet/graph/recursive/recursive.hpp>
#include <atnet/graph/reduce/reduce.hpp>
#include <atnet/graph/network/residual.hpp>
#include <atnet/graph/network/simulate.hpp>
#include <atnet/graph/batch/solution.hpp>
#include <atnet/graph/uncertainty/trust.hpp>

#include <atnet/io/json.hpp>
#include <atnet/io/network_io.hpp>

#include <atnet/tasks/answer_json.hpp>
#include <atnet/tasks/study_json.hpp>
#include <atnet/tasks/solve_file.hpp>
#include <atnet/tasks/solve_request.hpp>
