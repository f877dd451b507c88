/// \file
/// The umbrella header of gpmpc: Gaussian-process model predictive control.
#pragma once

/// \mainpage gpmpc
/// The public headers under include/gpmpc, `#include <gpmpc/gpmpc.hpp>` for all of them (except
/// the Ipopt and CHOLMOD parts). In the order a controller uses them:
///  - gp/: GpModel, fit_model() from logged data, load_model() and save_model();
///  - moments/: MomentEvaluator, the moments of z = g(w) at a Gaussian w;
///  - model/: NominalDynamics, the GP-augmented GpSystem and its Propagator;
///  - qp/: the stage-structured QPs of the namespace gpmpc::qp and their solvers behind
///    qp::StageQpSolver;
///  - mpc/: MpcProblem with its ChanceConstraint rows, LpvMpc (Algorithm 1) and, with
///    gpmpc::ipopt, NmpcController;
///  - sim/: ZohPlant and run_closed_loop().
///
/// The method, the tutorial and the conventions are in the repository's docs/ folder.

#include "gpmpc/fwd.hpp"
#include "gpmpc/version.hpp"

// gp/: kernel, regression, training, sparse dictionary, model files, online updates.
#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/fit.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/gp/online.hpp"
#include "gpmpc/gp/se_ard_kernel.hpp"
#include "gpmpc/gp/training.hpp"

// moments/: z = g(w) at w ~ N(μ, Σ).
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/moments/moments.hpp"

// model/: nominal dynamics, the GP-augmented system, mean–variance propagation (12).
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/moment_source.hpp"
#include "gpmpc/model/nominal_dynamics.hpp"
#include "gpmpc/model/propagation.hpp"
#include "gpmpc/model/residual_data.hpp"
#include "gpmpc/model/transition_learner.hpp"

// qp/: stage-structured QPs, condensing, the bundled active-set solvers, QP files.
#include "gpmpc/qp/qp.hpp"

// mpc/: the problem (20)–(21), the NMPC program (22), iterated LPV-MPC (Algorithm 1).
// The Ipopt controller is in gpmpc/mpc/nmpc.hpp (library gpmpc::ipopt).
#include "gpmpc/mpc/chance_constraints.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/lqr.hpp"
#include "gpmpc/mpc/nlp.hpp"
#include "gpmpc/mpc/plan.hpp"
#include "gpmpc/mpc/problem.hpp"

// sim/: zero-order-hold plants, the closed-loop runner and its metrics. The NMPC adapter is
// in gpmpc/sim/nmpc_controller_adapter.hpp (library gpmpc::ipopt).
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "gpmpc/sim/plant.hpp"
