/// \file
/// A closed loop shared by the LPV-MPC and NMPC runner tests: the model of VanDerPolSetup
/// controlling a continuous-time Van der Pol plant it does not match exactly.
#pragma once

#include <cmath>

#include "gpmpc/sim/plant.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc::test {

/// Van der Pol plant in continuous time with a velocity friction the model does not know
/// (the model's GP is random, not trained on it): the Euler model (Ts = 0.05) plus GP is only
/// an approximation, and closing the loop has to compensate.
struct VanDerPolLoop {
  VanDerPolSetup setup{11, 10};
  ZohPlant plant{2, 1,
                 [](double, const VectorXd& x, const VectorXd& u, VectorXd& xdot) {
                   xdot[0] = x[1];
                   xdot[1] = (1.0 - x[0] * x[0]) * x[1] - x[0] + u[0] - 0.4 * std::tanh(3.0 * x[1]);
                 },
                 0.05, 5};
  static void reference(Index k, Eigen::Ref<VectorXd> r) {
    const double t = 0.05 * double(k);
    r << 0.5 * std::sin(0.8 * t), 0.4 * std::cos(0.8 * t);
  }
};

}  // namespace gpmpc::test
