/// \file
/// What the QArm program writes beside the common report (report.hpp): the paper's Table 1
/// with our figures, and the CSV files its plotting script (plot.py) reads.
#pragma once

#include <filesystem>
#include <ostream>
#include <vector>

#include "gpmpc/sim/closed_loop.hpp"
#include "qarm/qarm_controllers.hpp"
#include "qarm/qarm_data.hpp"

namespace gpmpc::examples::qarm {

/// Table 1: per controller our figure with the paper's in brackets (tracking error after k0,
/// offline time, solver and simulation time per iteration, iterations per cycle, control cycle).
void print_table1(std::ostream& os, const std::vector<QarmRun>& runs);

/// `k,t,x,y,z,rx,ry,rz`: the end effector (forward kinematics of the logged joints) beside the
/// reference path, per step (Fig. 3).
void write_end_effector_csv(const std::filesystem::path& path, const ClosedLoopLog& log);

/// `k,iteration,difference,accelerated`: the scheduling difference (29) of each LPV iteration
/// and whether it was accelerated (31) (Fig. 4).
void write_scheduling_csv(const std::filesystem::path& path, const SchedulingTrace& trace);

/// `i,x1,x1_std,…,x8_std,u1,u1_std,…,u4_std`: the prediction at k = 0 over the horizon, the
/// input holding its last value at i = Np (Fig. 5).
void write_prediction_csv(const std::filesystem::path& path, const Prediction& prediction);

/// `k,q1,q2,q3,q4,x,y,z`: the training trajectory's joints and end effector, per sample.
void write_training_csv(const std::filesystem::path& path, const TrainingData& data);

}  // namespace gpmpc::examples::qarm
