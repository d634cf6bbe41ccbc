// Basic numeric types and physical constants shared by every layer of the engine.
//
// Units inside the engine: metres for lengths and for phase (optical path difference),
// radians for angles, seconds for time. Conversions from configuration units happen only in
// core/config.cpp.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <numbers>

namespace tomo {

using Index = Eigen::Index;

template <class T>
using Vec = Eigen::Matrix<T, Eigen::Dynamic, 1>;
template <class T>
using VecView = Eigen::Ref<Vec<T>>;  // writable view, never a copy
template <class T>
using ConstVecView = Eigen::Ref<const Vec<T>>;
template <class T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic>;

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kArcsec = kPi / (180.0 * 3600.0);  // radians per arcsecond
inline constexpr double kDeg = kPi / 180.0;                // radians per degree
inline constexpr double kInfinity = std::numeric_limits<double>::infinity();
inline constexpr double kR0Wavelength = 0.5e-6;  // r0 is quoted at 500 nm

}  // namespace tomo
