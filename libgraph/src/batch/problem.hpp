// Internal to libgraph: the pieces of the least-squares problem shared by the batch estimator,
// the marginals and the recursive estimator, one header each: the ATs' weights (weights.hpp), the
// frames' blocks (frame_index.hpp), the normal equations (normal_equations.hpp), the
// translation-only model (translation_model.hpp), the relative AT from a joint covariance
// (joint_relative.hpp).
#pragma once

#include "batch/frame_index.hpp"
#include "batch/joint_relative.hpp"
#include "batch/normal_equations.hpp"
#include "batch/translation_model.hpp"
#include "batch/weights.hpp"
