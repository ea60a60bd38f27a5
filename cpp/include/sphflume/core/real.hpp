// Scalar and vector types used everywhere in the engine.
//
// Real is declared once here so that a single-precision experiment is a one-line change.
// The default is double: a benchmark has to prove that a cheaper type keeps the answer.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace sphflume {

using Real = double;
using Vec2 = Eigen::Matrix<Real, 2, 1>;
using Index = std::int64_t;

inline constexpr Real pi = Real(3.14159265358979323846264338327950288);

}  // namespace sphflume
