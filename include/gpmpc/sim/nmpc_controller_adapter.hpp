/// \file
/// Adapter: NmpcController (Ipopt, NL-EM / NL-Taylor) as a closed-loop Controller. Programs
/// including this header link gpmpc::ipopt.
#pragma once

#include <string>

#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/sim/closed_loop.hpp"

namespace gpmpc {

/// One NmpcController::step's result as a ControllerOutput. `iterations` are Ipopt's; the
/// whole solve time is `total_time_s` (an NLP has no QP/simulation split, so qp_time_s and
/// simulation_time_s stay 0). `ok` is success or acceptable; otherwise the controller's finite
/// fallback plan is applied with ok = false. The status text is NmpcStatus's, with Ipopt's own
/// message after a failure.
inline ControllerOutput controller_output(const NmpcResult& r) {
  ControllerOutput o;
  o.input = r.input;
  o.iterations = r.iterations;
  o.total_time_s = r.total_time_s;
  o.ok = r.status == NmpcStatus::success || r.status == NmpcStatus::acceptable;
  o.status = to_string(r.status);
  if (!o.ok && !r.solver_message.empty()) o.status += " (" + r.solver_message + ")";
  return o;
}

/// The Controller that runs one NmpcController::step per control step (see
/// controller_output()), with the problem's horizon and output matrix C.
/// \param nmpc kept by reference (must outlive the returned controller).
inline Controller make_controller(NmpcController& nmpc) {
  return Controller(
      [&nmpc](Index, const VectorXd& x, const MatrixXd& reference) {
        return controller_output(nmpc.step(x, reference));
      },
      nmpc.problem().horizon(), nmpc.problem().system().output_matrix());
}

}  // namespace gpmpc
