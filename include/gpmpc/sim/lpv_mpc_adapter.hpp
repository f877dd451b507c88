/// \file
/// Adapter: LpvMpc (Algorithm 1) as a closed-loop Controller (no Ipopt needed).
#pragma once

#include <string>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/sim/closed_loop.hpp"

namespace gpmpc {

/// One LpvMpc::step's result as a ControllerOutput. `ok` is true when the step converged (29),
/// did not converge or reached its time budget (its plan of smallest merit is applied: not a
/// fallback, but counted by `converged` = false; with nloop = 1, Remark 2's mode, that is the
/// normal end); after a QP or
/// propagation failure LpvMpc still returns its best finite, in-box plan, which is applied
/// with ok = false.
/// The status text is LpvStatus's, with the QP's own status after a QP failure. Times are
/// LpvMpc's own split: QP, simulation (12) and total.
inline ControllerOutput controller_output(const LpvResult& r) {
  ControllerOutput o;
  o.input = r.input;
  o.iterations = r.iterations;
  o.qp_time_s = r.qp_time_s;
  o.simulation_time_s = r.simulation_time_s;
  o.total_time_s = r.total_time_s;
  o.ok = r.status == LpvStatus::converged || r.status == LpvStatus::not_converged ||
         r.status == LpvStatus::deadline;
  o.converged = r.status == LpvStatus::converged;
  o.status = to_string(r.status);
  if (r.status == LpvStatus::qp_failed)
    o.status += std::string(" (QP ") + qp::to_string(r.qp_status) + ")";
  return o;
}

/// The Controller that runs one LpvMpc::step per control step (see controller_output()),
/// with the problem's horizon and output matrix C.
/// \param lpv kept by reference (must outlive the returned controller).
inline Controller make_controller(LpvMpc& lpv) {
  return Controller(
      [&lpv](Index, const VectorXd& x, const MatrixXd& reference) {
        return controller_output(lpv.step(x, reference));
      },
      lpv.problem().horizon(), lpv.problem().system().output_matrix());
}

}  // namespace gpmpc
