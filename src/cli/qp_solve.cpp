// `gpmpc qp solve` (docs/cli.md).
#include "qp_solve.hpp"

#include <chrono>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "csv.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp_file.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#ifdef GPMPC_WITH_CHOLMOD
#include "gpmpc/qp/cholmod/solver.hpp"
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#endif

namespace gpmpc::cli {

namespace {

using ordered_json = nlohmann::ordered_json;
namespace qp = gpmpc::qp;

/// What one solve gives the printed object.
struct Answer {
  qp::Status status = qp::Status::not_set_up;
  int iterations = 0;
  double objective = 0.0;
  VectorXd x;
  qp::ActiveSet active;
  double seconds = 0.0;
};

/// An active set as one string: a character per bound, '/', a character per row; '.' inactive,
/// 'l' lower side, 'u' upper side.
std::string active_text(const qp::ActiveSet& active) {
  auto letter = [](qp::Side s) {
    return s == qp::Side::lower ? 'l' : s == qp::Side::upper ? 'u' : '.';
  };
  std::string out;
  for (qp::Side s : active.bounds) out += letter(s);
  out += '/';
  for (qp::Side s : active.rows) out += letter(s);
  return out;
}

/// Parses active_text() for a problem with `bounds` bounds and `rows` rows.
qp::ActiveSet parse_active(const std::string& text, Index bounds, Index rows) {
  const std::string expected = "expected " + std::to_string(bounds) + " characters of .lu, '/', " +
                               std::to_string(rows) +
                               " characters of .lu (the \"active\" of a "
                               "solve with this solver)";
  const auto slash = text.find('/');
  if (slash == std::string::npos || static_cast<Index>(slash) != bounds ||
      static_cast<Index>(text.size() - slash - 1) != rows)
    throw InputError("--warm: " + expected);
  qp::ActiveSet active;
  for (std::size_t k = 0; k < text.size(); ++k) {
    if (k == slash) continue;
    const char c = text[k];
    if (c != '.' && c != 'l' && c != 'u')
      throw InputError("--warm: character " + std::to_string(k + 1) + " is '" + std::string(1, c) +
                       "'; " + expected);
    const qp::Side s = c == 'l' ? qp::Side::lower : c == 'u' ? qp::Side::upper : qp::Side::inactive;
    (k < slash ? active.bounds : active.rows).push_back(s);
  }
  return active;
}

/// Setup and solve, timed together (what a one-off solve costs); the solver's setup validates
/// the data and throws std::invalid_argument, reported as bad input.
template <class Solve>
Answer timed(Solve&& solve) {
  const auto start = std::chrono::steady_clock::now();
  Answer answer;
  try {
    solve(answer);
  } catch (const std::invalid_argument& e) {
    throw InputError(e.what());
  }
  answer.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return answer;
}

/// Copies a solver's result into the answer.
template <class Result>
void take(Answer& answer, qp::Status status, const Result& r, const VectorXd& x) {
  answer.status = status;
  answer.iterations = r.iterations;
  answer.objective = r.objective;
  answer.x = x;
  answer.active = r.active;
}

Answer solve_dense_file(const qp::dense::Qp& problem, const std::string& solver,
                        const std::string& warm) {
  if (solver == "dense")
    return timed([&](Answer& a) {
      qp::dense::Solver s(problem);
      const qp::Status status =
          warm.empty() ? s.solve() : s.solve(parse_active(warm, problem.n(), problem.m()));
      take(a, status, s.result(), s.result().x);
    });
#ifdef GPMPC_WITH_CHOLMOD
  if (solver == "sparse")
    return timed([&](Answer& a) {
      qp::cholmod::Solver s(qp::cholmod::Qp::from_dense(problem));
      const qp::Status status =
          warm.empty() ? s.solve() : s.solve(parse_active(warm, problem.n(), problem.m()));
      take(a, status, s.result(), s.result().x);
    });
#endif
  throw InputError("--solver " + solver + " does not take a dense QP file (use dense" +
                   std::string(has_sparse_qp_solver() ? " or sparse)" : ")"));
}

template <class StageSolver>
Answer solve_stage_with(const qp::StageQp& problem, const std::string& warm) {
  return timed([&](Answer& a) {
    StageSolver s;
    s.setup(problem);
    qp::Status status = qp::Status::not_set_up;
    if (warm.empty()) {
      status = s.solve();
    } else {
      const qp::ActiveSet& shape = s.solution().active;  // sized by setup
      status = s.solve(parse_active(warm, static_cast<Index>(shape.bounds.size()),
                                    static_cast<Index>(shape.rows.size())));
    }
    take(a, status, s.solution(), s.solution().u);
  });
}

Answer solve_stage_file(const qp::StageQp& problem, const std::string& solver,
                        const std::string& warm) {
  if (solver == "dense") return solve_stage_with<qp::CondensingSolver>(problem, warm);
  if (solver == "riccati") return solve_stage_with<qp::RiccatiSolver>(problem, warm);
#ifdef GPMPC_WITH_CHOLMOD
  if (solver == "sparse") return solve_stage_with<qp::MultipleShootingSolver>(problem, warm);
#endif
  throw InputError("--solver " + solver + ": unknown solver (expected " +
                   std::string(has_sparse_qp_solver() ? kQpSolvers : "dense or riccati") + ")");
}

}  // namespace

bool has_sparse_qp_solver() {
#ifdef GPMPC_WITH_CHOLMOD
  return true;
#else
  return false;
#endif
}

int run_qp_solve(const QpSolveArgs& args) {
  if (!args.solver.empty() && args.solver != "dense" && args.solver != "riccati" &&
      args.solver != "sparse")
    throw InputError("--solver: unknown solver '" + args.solver + "' (expected " + kQpSolvers +
                     ")");
  if (args.solver == "sparse" && !has_sparse_qp_solver())
    throw InputError("--solver sparse: this gpmpc was built without CHOLMOD (GPMPC_WITH_CHOLMOD)");
  const std::string text = read_text(args.file, "QP file");
  Answer answer;
  try {
    if (qp::qp_file_form(text) == qp::QpFileForm::dense) {
      const qp::dense::Qp problem = qp::dense_qp_from_text(text);
      answer = solve_dense_file(problem, args.solver.empty() ? "dense" : args.solver, args.warm);
    } else {
      const qp::StageQp problem = qp::stage_qp_from_text(text);
      answer = solve_stage_file(problem, args.solver.empty() ? "riccati" : args.solver, args.warm);
    }
  } catch (const std::invalid_argument& e) {  // the file's text: "qp file line N: ..."
    throw InputError(display_name(args.file) + ": " + e.what());
  }
  ordered_json out;
  out["status"] = qp::to_string(answer.status);
  out["iterations"] = answer.iterations;
  out["objective"] = answer.objective;
  ordered_json x = ordered_json::array();
  for (Index k = 0; k < answer.x.size(); ++k) x.push_back(answer.x[k]);
  out["x"] = x;
  out["time_s"] = answer.seconds;
  out["active"] = active_text(answer.active);
  std::cout << out.dump() << "\n";
  return 0;
}

}  // namespace gpmpc::cli
