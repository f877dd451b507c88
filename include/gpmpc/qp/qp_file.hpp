/// \file
/// Plain-text QP files `gpmpc.qp/1` (documented in docs/qp.md): the dense (condensed) form
/// `H, f, A, lower, upper, lb, ub, constant` and the stage-structured form, so a failing or
/// slow QP met in a closed loop can be replayed in a test or a benchmark and fed to another
/// solver. Doubles are written with 17 significant digits: write → read → write is
/// byte-identical and the data read back are bitwise those written.
///
/// The reader is strict (fixed order of keywords, declared sizes checked) and throws
/// std::invalid_argument "qp file line N: expected …, found …". It does not validate the
/// values (NaN, lower > upper are kept): a QP that made a solver fail must stay readable;
/// the solver's setup validates.
#pragma once

#include <string>

#include "gpmpc/qp/dense/model.hpp"
#include "gpmpc/qp/stage_qp.hpp"

namespace gpmpc::qp {

/// The dense QP as `gpmpc.qp/1 dense` text.
std::string to_text(const dense::Qp& qp);

/// The stage-structured QP as `gpmpc.qp/1 stage` text.
std::string to_text(const StageQp& qp);

/// The two forms of a `gpmpc.qp/1` file.
enum class QpFileForm { dense, stage };

/// The form `text` declares on its first line that is not blank or a comment.
/// \throws std::invalid_argument "qp file line N: expected 'gpmpc.qp/1 dense' or …".
QpFileForm qp_file_form(const std::string& text);

/// Parses `gpmpc.qp/1 dense` text. \throws std::invalid_argument with the line number.
dense::Qp dense_qp_from_text(const std::string& text);

/// Parses `gpmpc.qp/1 stage` text. \throws std::invalid_argument with the line number.
StageQp stage_qp_from_text(const std::string& text);

/// Writes to_text(qp) to `path`. \throws std::runtime_error if the file cannot be written.
void save_qp(const dense::Qp& qp, const std::string& path);
/// Writes to_text(qp) to `path`. \throws std::runtime_error if the file cannot be written.
void save_qp(const StageQp& qp, const std::string& path);
/// Reads a dense QP file. \throws std::runtime_error (cannot open) or std::invalid_argument
/// ("<path>: qp file line N: …").
dense::Qp load_dense_qp(const std::string& path);
/// Reads a stage-structured QP file. \throws as load_dense_qp().
StageQp load_stage_qp(const std::string& path);

}  // namespace gpmpc::qp
