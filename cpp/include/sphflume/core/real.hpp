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

// A small pair term called from a vectorised loop: inlined whatever the compiler's budget for
// the translation unit (GCC stops inlining plain `inline` helpers once a unit has grown by its
// inline-unit-growth limit, and a pair loop with an out-of-line term is no longer vectorised:
// measured, 2026-12-24, a larger symmetric_rates cost sum_fluid_pairs its inlined fill_pair,
// 2.6 % more instructions per step).
#define SPHFLUME_INLINE [[gnu::always_inline]] inline

inline constexpr Real pi = Real(3.14159265358979323846264338327950288);

}  // namespace sphflume
