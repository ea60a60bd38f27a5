// The one table from the case's words to the precompiled pair-loop instantiations
// (design.md §3). A combination outside the table is refused at validation with the list of
// supported ones.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/neighbours/cell_grid.hpp>
#include <sphflume/pipeline/pair_loop.hpp>

#include <string>
#include <vector>

namespace sphflume::pipeline {

using RatesFn = RatesResult (*)(const Config&, const ParticleView&, const CellGrid&);
using SpsFn = Index (*)(const Config&, const ParticleView&, const CellGrid&);
using FluxFn = void (*)(const Config&, const ParticleView&, const CellGrid&,
                        const std::vector<Real>& edges, Real x_lo, Real x_hi,
                        std::vector<Real>& flux);

// Name of the pair-viscosity policy implied by (viscosity, turbulence), or "" if unsupported.
std::string viscosity_policy(const Config& c);
// "kernel/diffusion/viscosity_policy/pressure_form" of this config.
std::string combination_name(const Config& c);
RatesFn find_rates(const Config& c);  // throws std::invalid_argument
SpsFn find_sps(const Config& c);
FluxFn find_flux(const Config& c);  // the shear-flux probe of the same combination
std::vector<std::string> supported_combinations();

}  // namespace sphflume::pipeline
