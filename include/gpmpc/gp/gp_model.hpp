/// \file
/// A vector-valued GP g: R^D → R^nz made of independent scalar outputs, eq. (5).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/gp/gp_output.hpp"

namespace gpmpc {

/// nz independent scalar GPs on a common input w ∈ R^D. Each output has its own
/// hyperparameters and its own dictionary (sizes may differ, e.g. 200/30/100).
template <typename Scalar>
class GpModelTpl {
 public:
  using Output = GpOutputTpl<Scalar>;
  using Vector = VectorX<Scalar>;

  GpModelTpl() = default;

  /// \throws std::invalid_argument if there is no output or the outputs' input dimensions differ.
  explicit GpModelTpl(std::vector<Output> outputs) : outputs_(std::move(outputs)) {
    if (outputs_.empty()) throw std::invalid_argument("a GP model needs at least one output");
    for (std::size_t i = 1; i < outputs_.size(); ++i)
      if (outputs_[i].input_dim() != outputs_[0].input_dim())
        throw std::invalid_argument("output " + std::to_string(i) + " has input dimension " +
                                    std::to_string(outputs_[i].input_dim()) + " but output 0 has " +
                                    std::to_string(outputs_[0].input_dim()));
  }

  Index input_dim() const { return outputs_.empty() ? 0 : outputs_[0].input_dim(); }  ///< D
  Index output_dim() const { return static_cast<Index>(outputs_.size()); }            ///< nz
  const Output& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  const std::vector<Output>& outputs() const { return outputs_; }
  /// Largest dictionary over the outputs (sizes workspaces).
  Index max_dictionary_size() const {
    Index n = 0;
    for (const auto& o : outputs_) n = std::max(n, o.size());
    return n;
  }

  /// Posterior means of all outputs at w into `mean` (size nz). Does not allocate.
  template <typename Derived, typename OutDerived>
  void mean(const Eigen::MatrixBase<Derived>& w, const Eigen::MatrixBase<OutDerived>& mean) const {
    auto& out = const_cast<Eigen::MatrixBase<OutDerived>&>(mean);
    for (Index i = 0; i < output_dim(); ++i) out[i] = output(i).mean(w);
  }

  template <typename NewScalar>
  GpModelTpl<NewScalar> cast() const {
    std::vector<GpOutputTpl<NewScalar>> outs;
    outs.reserve(outputs_.size());
    for (const auto& o : outputs_) outs.push_back(o.template cast<NewScalar>());
    return GpModelTpl<NewScalar>(std::move(outs));
  }

 private:
  std::vector<Output> outputs_;
};

}  // namespace gpmpc
