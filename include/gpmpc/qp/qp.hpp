/// \file
/// The qp/ layer in one include: stage-structured QPs, condensing, the dense dual active-set
/// solver, the sparse Riccati-based active-set solver, the stage-level solver interface and QP
/// files. See docs/qp.md.
#pragma once

#include "gpmpc/qp/common.hpp"
#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/dense/results.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp_file.hpp"
#include "gpmpc/qp/soft_lifting.hpp"
#include "gpmpc/qp/sparse/model.hpp"
#include "gpmpc/qp/sparse/results.hpp"
#include "gpmpc/qp/sparse/solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "gpmpc/qp/stage_solver.hpp"
