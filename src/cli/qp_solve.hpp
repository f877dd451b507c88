// `gpmpc qp solve`: solve a gpmpc.qp/1 file with one of the bundled QP solvers (docs/cli.md).
#pragma once

#include <string>

namespace gpmpc::cli {

/// Arguments of `gpmpc qp solve`.
struct QpSolveArgs {
  std::string file;
  std::string solver;  // dense, riccati or sparse; empty: dense for a dense file, riccati for stage
  std::string warm;    // an active set as printed in "active", or empty (cold solve)
};

/// The solver names `--solver` takes, in the order the help lists them.
inline const char* const kQpSolvers = "dense, riccati or sparse";

/// Whether this build has the sparse (CHOLMOD) solver.
bool has_sparse_qp_solver();

/// Reads, solves and prints one JSON object; returns the exit status (0: solved, whatever the
/// QP's status). \throws InputError for an unreadable or malformed file, an unknown solver, a
/// solver that does not take the file's form, or a warm start of the wrong sizes.
int run_qp_solve(const QpSolveArgs& args);

}  // namespace gpmpc::cli
