/// \file
/// The umbrella header of gpmpc: Gaussian-process model predictive control.
#pragma once

#include "gpmpc/fwd.hpp"
#include "gpmpc/version.hpp"

// gp/: kernel, regression, training, sparse dictionary, model files.
#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/fit.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/gp/se_ard_kernel.hpp"
#include "gpmpc/gp/training.hpp"

// moments/: z = g(w) at w ~ N(μ, Σ).
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/moments/moments.hpp"
