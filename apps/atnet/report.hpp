// Printing ATs for people (text) and scripts (JSON).
#pragma once

#include <string>
#include <vector>

#include "atnet/approx_transform.hpp"
#include "atnet/first_order_test.hpp"
#include "atnet/gaussian.hpp"
#include "atnet/io/json.hpp"
#include "atnet/tasks/answer_json.hpp"
#include "atnet/top_view.hpp"

namespace atnet::cli {

// The JSON writer, a mean's layout and fmt() are the library's (atnet/io/json.hpp); an AT's
// position ellipse is libat's (atnet/top_view.hpp).
using atnet::planar_position;
using atnet::position_ellipse;
using atnet::io::fmt;
using atnet::io::Json;
using atnet::io::mean_list;

using atnet::tasks::PrintOptions;
using atnet::tasks::json_at;  // "mean", "covariance", "sigma" and "ellipse" keys

/// Text block for an AT: mean, standard deviations, covariance, ellipse.
template <class Pose>
std::string describe(const atnet::ApproxTransform<Pose>& a, const PrintOptions& o,
                     const std::string& indent = "  ");

/// Text of the full-dimensional first-order test (first_order_test.hpp): the verdict, the share
/// of samples in the first-order regions, the mean NEES, and where it fails what failed with the
/// sampled covariance (the better answer).
template <class Pose>
std::string describe_first_order_test(const atnet::FirstOrderTest<Pose>& t);

}  // namespace atnet::cli
