// The identity preconditioner: M^-1 r = r (plain conjugate gradient).
#pragma once

#include "core/types.hpp"

namespace tomo {

template <class T>
class IdentityPreconditioner {
 public:
  using Scalar = T;
  explicit IdentityPreconditioner(Index n) : n_(n) {}
  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  void apply(ConstVecView<T> r, VecView<T> z) const noexcept { z = r; }
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { z = r; }

 private:
  Index n_;
};

}  // namespace tomo
