#include "preconditioners/preconditioner.hpp"

namespace tomo {

const char* to_string(PreconditionerKind p) {
  switch (p) {
    case PreconditionerKind::kFourier: return "fd";
    case PreconditionerKind::kJacobi: return "jacobi";
    case PreconditionerKind::kIdentity: return "none";
    case PreconditionerKind::kTwoLevel: return "fd-coarse";
  }
  return "unknown";
}

std::optional<PreconditionerKind> parse_preconditioner(std::string_view name) {
  for (PreconditionerKind p : kPreconditionerKinds)
    if (name == to_string(p)) return p;
  return std::nullopt;
}

template <class T>
typename Preconditioner<T>::Impl Preconditioner<T>::make(const SystemGeometry& g,
                                                         const NormalOperator<T>& a,
                                                         const PreconditionerOptions& o) {
  switch (o.kind) {
    case PreconditionerKind::kFourier: {
      FourierOptions fo = o.fourier;
      fo.threads = o.threads;
      // A float solver's FD work is in float already: fourier_in_float changes nothing there.
      if (std::is_same_v<T, double> && o.fourier_in_float)
        return Impl(std::in_place_index<3>, std::make_unique<InFloat>(g, fo));
      return Impl(std::in_place_index<2>, std::make_unique<FourierPreconditioner<T>>(g, fo));
    }
    case PreconditionerKind::kJacobi: return Impl(std::in_place_index<1>, g, a);
    case PreconditionerKind::kTwoLevel: {
      FourierOptions fo = o.fourier;
      fo.threads = o.threads;
      return Impl(std::in_place_index<4>, std::make_unique<TwoLevelPreconditioner<T>>(
                                              g, a, o.coarse_spacing, fo, o.coarse_layer_spacings));
    }
    case PreconditionerKind::kIdentity: break;
  }
  return Impl(std::in_place_index<0>, g.n_unknowns());
}

template <class T>
Preconditioner<T>::Preconditioner(const SystemGeometry& g, const NormalOperator<T>& a,
                                  const PreconditionerOptions& options)
    : kind_(options.kind), n_(g.n_unknowns()), impl_(make(g, a, options)) {}

template <class T>
bool Preconditioner<T>::fourier_in_float() const {
  return std::is_same_v<T, float> ? is_fourier(kind_) : impl_.index() == 3;
}

template class Preconditioner<float>;
template class Preconditioner<double>;

}  // namespace tomo
