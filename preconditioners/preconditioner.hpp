// The one preconditioner factory: any of the engine's preconditioners, chosen by kind or by
// name, behind one LinearOperator. The reconstructor, `tomo converge`, `tomo run` and the C
// interface all build theirs here, and the names are parsed here only.
//
//   fd      FourierPreconditioner (fourier.hpp): FDPCG, the default;
//   jacobi  JacobiPreconditioner (jacobi.hpp): the inverse diagonal of A;
//   none    IdentityPreconditioner (identity.hpp): plain CG;
//   fd-coarse  TwoLevelPreconditioner (two_level.hpp): FD plus a Galerkin coarse-space
//           correction that sees the footprints (fewer iterations from cold, a dearer apply
//           and a set-up of seconds: one A per probe group of coarse nodes and a sparse
//           Cholesky factorisation).
//
// With `fourier_in_float`, a double preconditioner of kind fd runs in float
// (FourierPreconditionerInFloat); float preconditioners always do, so there it changes nothing.
// apply dispatches once per call (a std::variant), never per value.
#pragma once

#include <memory>
#include <optional>
#include <string_view>
#include <variant>
#include <vector>

#include "preconditioners/fourier.hpp"
#include "preconditioners/identity.hpp"
#include "preconditioners/jacobi.hpp"
#include "preconditioners/two_level.hpp"

namespace tomo {

// The order is the C interface's preconditioner codes (0 fd, 1 jacobi, 2 none, 3 fd-coarse).
enum class PreconditionerKind { kFourier, kJacobi, kIdentity, kTwoLevel };

// "fd", "jacobi", "none", "fd-coarse".
const char* to_string(PreconditionerKind p);
// The kind of a name, or nothing for a name that is none of them.
std::optional<PreconditionerKind> parse_preconditioner(std::string_view name);
// The names, for messages and option help (every kind's to_string, in order; tested).
inline constexpr const char* kPreconditionerNames = "fd, jacobi, none or fd-coarse";
// Every kind, in the enumeration's order.
inline constexpr PreconditionerKind kPreconditionerKinds[] = {PreconditionerKind::kFourier,
                                                              PreconditionerKind::kJacobi,
                                                              PreconditionerKind::kIdentity,
                                                              PreconditionerKind::kTwoLevel};
// Whether the kind is built on the FD preconditioner (fd, fd-coarse).
constexpr bool is_fourier(PreconditionerKind p) {
  return p == PreconditionerKind::kFourier || p == PreconditionerKind::kTwoLevel;
}

struct PreconditionerOptions {
  PreconditionerKind kind = PreconditionerKind::kFourier;
  FourierOptions fourier;                  // fd only; its threads are `threads`
  bool fourier_in_float = false;           // fd in double only: the FD work in float
  int coarse_spacing = 4;                  // fd-coarse only: fine nodes between coarse nodes
  std::vector<int> coarse_layer_spacings;  // fd-coarse only: one per layer (empty: the above)
  int threads = 0;                         // 0: OpenMP's default
};

template <class T>
class Preconditioner {
 public:
  using Scalar = T;
  // `a`: the normal operator it preconditions (Jacobi probes its diagonal; the others read
  // the geometry alone). Set-up only: allocates, may throw.
  Preconditioner(const SystemGeometry& g, const NormalOperator<T>& a,
                 const PreconditionerOptions& options = {});

  [[nodiscard]] Index rows() const { return n_; }
  [[nodiscard]] Index cols() const { return n_; }
  [[nodiscard]] PreconditionerKind kind() const { return kind_; }
  // Whether the FD work runs in float (fd in float or in double with fourier_in_float);
  // false for the other kinds.
  [[nodiscard]] bool fourier_in_float() const;

  void apply(ConstVecView<T> r, VecView<T> z) const noexcept {
    std::visit([&](const auto& p) { deref(p).apply(r, z); }, impl_);
  }
  void apply_adjoint(ConstVecView<T> r, VecView<T> z) const noexcept { apply(r, z); }

 private:
  // FourierPreconditioner holds FFTW plans on its own buffers, so it is neither copied nor
  // moved: it lives behind a pointer.
  using InFloat = std::conditional_t<std::is_same_v<T, double>, FourierPreconditionerInFloat,
                                     FourierPreconditioner<float>>;
  using Impl = std::variant<IdentityPreconditioner<T>, JacobiPreconditioner<T>,
                            std::unique_ptr<FourierPreconditioner<T>>, std::unique_ptr<InFloat>,
                            std::unique_ptr<TwoLevelPreconditioner<T>>>;
  template <class P>
  static const P& deref(const P& p) {
    return p;
  }
  template <class P>
  static const P& deref(const std::unique_ptr<P>& p) {
    return *p;
  }
  static Impl make(const SystemGeometry& g, const NormalOperator<T>& a,
                   const PreconditionerOptions& o);

  PreconditionerKind kind_;
  Index n_;
  Impl impl_;
};

}  // namespace tomo
