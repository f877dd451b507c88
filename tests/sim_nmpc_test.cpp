// The closed-loop runner with the Ipopt NMPC (NL-EM) through its adapter. Needs gpmpc::ipopt.
#include <gtest/gtest.h>

#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"
#include "support/vanderpol_loop.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

TEST(ClosedLoop, NmpcAdapterRunsNlEm) {
  VanDerPolLoop v;
  NmpcController nmpc(v.setup.problem);
  const VectorXd x0 = (VectorXd(2) << 1.0, 0.0).finished();
  ClosedLoopSettings s;
  s.steps = 10;
  s.horizon = v.setup.problem.horizon();
  const ClosedLoopResult res =
      run_closed_loop(v.plant, make_controller(nmpc), VanDerPolLoop::reference, x0, s);
  EXPECT_EQ(res.metrics.rejected_inputs, 0);
  EXPECT_EQ(res.metrics.controller_failures, 0);
  EXPECT_GT(res.metrics.iterations_mean, 0.0);
  EXPECT_GT(res.metrics.cycle_time_mean_s, 0.0);
  EXPECT_EQ(res.metrics.qp_time_mean_s, 0.0);
}

}  // namespace
}  // namespace gpmpc
