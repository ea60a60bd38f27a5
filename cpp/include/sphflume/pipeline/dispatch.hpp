// The one table from the case's words to the precompiled pair passes (design.md §3).
//
// A combination is (kernel, density diffusion, pair viscosity, pressure form), keyed by the
// Config's enums. Its entry holds every pass that runs over pairs, all instantiated with the
// same kernel, so the kernel is chosen once: the rates loop, the SPS strain pass, the Adami
// wall pass and the shear-flux probe (which needs no diffusion and is instantiated over the
// kernel, viscosity and pressure form only). A combination outside the table is refused at
// validation with the list of supported ones.
#pragma once

#include <sphflume/core/config.hpp>
#include <sphflume/neighbours/neighbour_list.hpp>
#include <sphflume/physics/equation_of_state.hpp>
#include <sphflume/physics/viscosity.hpp>
#include <sphflume/pipeline/pair_loop.hpp>

#include <string>
#include <vector>

namespace sphflume::pipeline {

using RatesFn = RatesResult (*)(const Config&, const ParticleView&, physics::Prepared&,
                                const NeighbourList&, bool parallel);
using SpsFn = Index (*)(const Config&, const ParticleView&, physics::Prepared&,
                        const NeighbourList&, bool parallel);
using AdamiFn = Index (*)(const Config&, const physics::Tait&, const ParticleView&,
                          physics::Prepared&, const NeighbourList&, bool parallel);
using FluxFn = void (*)(const Config&, const ParticleView&, const physics::Prepared&,
                        const NeighbourList&, const std::vector<Real>& edges, Real x_lo,
                        Real x_hi, std::vector<Real>& flux);

struct Combination {
  KernelKind kernel;
  DiffusionKind diffusion;
  viscosity::Policy viscosity;
  PressureForm pressure;
  bool operator<(const Combination& o) const;
  std::string name() const;  // "kernel/diffusion/viscosity/pressure_form"
};

// Every pass over pairs of one combination.
struct PairPasses {
  RatesFn rates = nullptr;
  SpsFn sps = nullptr;      // the SPS strain pass (used with a turbulence model)
  AdamiFn adami = nullptr;  // Adami wall pressure / no-slip pass (used when chosen)
  FluxFn flux = nullptr;    // shear-flux probe
};

// The combination of a config; throws std::invalid_argument for a (viscosity, turbulence)
// pair no policy implements.
Combination combination_of(const Config& c);
std::string combination_name(const Config& c);
const PairPasses& find(const Config& c);  // throws std::invalid_argument
std::vector<std::string> supported_combinations();

}  // namespace sphflume::pipeline
