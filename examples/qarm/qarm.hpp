/// \file
/// The paper's headline example (§5.1): a Quanser QArm (4-DOF robot arm) under computed-torque
/// control whose assumed rigid-body model differs from the real arm; three GPs learn the
/// resulting acceleration error and GP-MPC compensates it. The example's library in three
/// parts, each with its own header:
/// - qarm_model.hpp: the arm (rigid-body dynamics, kinematics, the true arm's perturbation,
///   the computed-torque plant (36), the mismatch measures (39), the ZOH discretisation);
/// - qarm_data.hpp: the training trajectory, the GP data and the fit of the three GPs;
/// - qarm_controllers.hpp: the prediction model (41), the problem, the reference and the
///   controllers of Table 1.
/// The program (main.cpp) adds qarm_report.hpp: Table 1 beside the paper's and the CSV files
/// of the plots.
#pragma once

#include "qarm/qarm_controllers.hpp"
#include "qarm/qarm_data.hpp"
#include "qarm/qarm_model.hpp"
