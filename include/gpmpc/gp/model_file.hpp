/// \file
/// The model file format `gpmpc.gp/1` (JSON); see docs/model-format.md.
#pragma once

#include <string>

#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc {

/// The model as `gpmpc.gp/1` JSON text. Doubles are written with round-trip precision, so
/// save → load → save is byte-identical and a reloaded model predicts bitwise the same.
/// \throws std::invalid_argument if the model has no outputs (a default-constructed GpModel).
std::string to_json(const GpModel& model);

/// Parses `gpmpc.gp/1` JSON text. Any text either loads or throws std::invalid_argument
/// (fuzzed, see fuzz/); a loaded model has a finite factorisation (L, β, K⁻¹).
/// \throws std::invalid_argument naming the field and output index of the first problem
///         (missing field, wrong length, non-positive std, NaN/Inf, a signal_std whose square
///         overflows, unknown kernel or format), or the output whose Gram matrix is not
///         positive definite or whose factorisation overflows.
GpModel from_json(const std::string& text);

/// Writes to_json(model) to `path`. \throws std::runtime_error if the file cannot be written.
void save_model(const GpModel& model, const std::string& path);

/// Reads a model from `path`. \throws std::runtime_error if the file cannot be read, and
/// std::invalid_argument (prefixed with the path) if it is malformed.
GpModel load_model(const std::string& path);

}  // namespace gpmpc
