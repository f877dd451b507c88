/// \file
/// A vector-valued GP g: R^D → R^nz made of independent scalar outputs, eq. (5).
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/gp/gp_output.hpp"

namespace gpmpc {

/// nz independent scalar GPs on a common input w ∈ R^D. Each output has its own
/// hyperparameters and its own dictionary (sizes may differ, e.g. 200/30/100).
///
/// A model can be rewritten in place while evaluators and propagators refer to it (online
/// learning, docs/online.md): reserve() sizes the outputs' storage at setup, then assign() or
/// OnlineGpOutput::copy_to() replace outputs without allocating and advance revision(), which
/// every MomentEvaluator of the model compares at its next evaluate() to refresh what it
/// precomputed.
template <typename Scalar>
class GpModelTpl {
 public:
  using Output = GpOutputTpl<Scalar>;  ///< One output of the model.
  using Vector = VectorX<Scalar>;      ///< Vector of the scalar type.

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
  /// Output i < output_dim().
  const Output& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  /// All outputs, in order.
  const std::vector<Output>& outputs() const { return outputs_; }
  /// Largest dictionary over the outputs.
  Index max_dictionary_size() const {
    Index n = 0;
    for (const auto& o : outputs_) n = std::max(n, o.size());
    return n;
  }
  /// Largest capacity over the outputs (GpOutputTpl::capacity(); sizes workspaces).
  Index max_capacity() const {
    Index n = 0;
    for (const auto& o : outputs_) n = std::max(n, o.capacity());
    return n;
  }
  /// Advances whenever an output is rewritten in place (assign(), OnlineGpOutput::copy_to()).
  std::uint64_t revision() const { return revision_; }

  /// GpOutputTpl::reserve(capacity) for every output. Setup only: allocates.
  /// \throws std::invalid_argument if an output holds more than `capacity` points.
  void reserve(Index capacity) {
    for (std::size_t i = 0; i < outputs_.size(); ++i) {
      try {
        outputs_[i].reserve(capacity);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
      }
    }
  }

  /// Rewrites every output as `source`'s (cast to Scalar) in place and advances revision():
  /// no allocation when each output's capacity holds its new dictionary (a model cast from a
  /// reserved one keeps its capacities). For a re-trained model or a cast copy to follow its
  /// double original.
  /// \throws std::invalid_argument if the models' numbers of outputs or input dimensions differ.
  template <typename OtherScalar>
  void assign(const GpModelTpl<OtherScalar>& source) {
    if (source.output_dim() != output_dim() || source.input_dim() != input_dim())
      throw std::invalid_argument(
          "GpModel::assign: the source has " + std::to_string(source.output_dim()) +
          " outputs on " + std::to_string(source.input_dim()) + " inputs, this model " +
          std::to_string(output_dim()) + " on " + std::to_string(input_dim()));
    for (Index i = 0; i < output_dim(); ++i)
      outputs_[static_cast<std::size_t>(i)].assign(source.output(i));
    ++revision_;
  }

  /// Posterior means of all outputs at w into `mean` (size nz). Does not allocate.
  template <typename Derived, typename OutDerived>
  void mean(const Eigen::MatrixBase<Derived>& w, const Eigen::MatrixBase<OutDerived>& mean) const {
    auto& out = const_cast<Eigen::MatrixBase<OutDerived>&>(mean);
    for (Index i = 0; i < output_dim(); ++i) out[i] = output(i).mean(w);
  }

  /// The model with its data converted to NewScalar (e.g. an AD scalar).
  template <typename NewScalar>
  GpModelTpl<NewScalar> cast() const {
    std::vector<GpOutputTpl<NewScalar>> outs;
    outs.reserve(outputs_.size());
    for (const auto& o : outputs_) outs.push_back(o.template cast<NewScalar>());
    return GpModelTpl<NewScalar>(std::move(outs));
  }

 private:
  // Rewrites outputs in place (copy_to) and advances the revision.
  friend class OnlineGpOutput;

  std::vector<Output> outputs_;
  std::uint64_t revision_ = 0;
};

}  // namespace gpmpc
