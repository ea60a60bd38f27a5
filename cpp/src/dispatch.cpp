#include <sphflume/boundaries/wall_particles.hpp>
#include <sphflume/kernels/cubic_spline.hpp>
#include <sphflume/kernels/wendland_c2.hpp>
#include <sphflume/physics/density_diffusion.hpp>
#include <sphflume/physics/pressure_gradient.hpp>
#include <sphflume/physics/viscosity.hpp>
#include <sphflume/pipeline/dispatch.hpp>

#include <map>
#include <stdexcept>
#include <tuple>

namespace sphflume::pipeline {
namespace {

template <class... T>
struct List {};

using Kernels = List<kernels::WendlandC2, kernels::CubicSpline>;
using Diffusions =
    List<density_diffusion::None, density_diffusion::Molteni2009, density_diffusion::Fourtakas2019>;
using Viscosities =
    List<viscosity::None, viscosity::Laminar, viscosity::Artificial, viscosity::LaminarSps,
         viscosity::LaminarEddy>;
using Pressures = List<pressure_gradient::OverRhoSquared, pressure_gradient::OverRhoProduct>;

template <class K, class D, class V, class P>
RatesResult rates(const Config& c, const ParticleView& v, physics::Prepared& pr,
                  const NeighbourList& nl, bool parallel) {
  PairTerms<K, D, V, P> t(c);
  t.parallel = parallel;
  return compute_rates(t, v, pr, nl);
}

template <class K, class V, class P>
void flux(const Config& c, const ParticleView& v, const physics::Prepared& pr,
          const NeighbourList& nl, const std::vector<Real>& edges, Real x_lo, Real x_hi,
          std::vector<Real>& out) {
  const Real wall_shear = c.bed == BedModel::wall_function && c.wall_function_form == WallFunctionForm::force ? 0 : 1;
  shear_flux(K(c), V(c), P(c), c.eta2(), wall_shear, v, pr, nl, edges, x_lo, x_hi, out);
}

template <class K>
Index sps(const Config& c, const ParticleView& v, physics::Prepared& pr,
          const NeighbourList& nl, bool parallel) {
  const turbulence::EddyViscosity eddy(c);
  const Real dl = c.sps_filter();
  return compute_sps_stress(K(c), eddy, c.ci * dl * dl, v, pr, nl, parallel,
                            c.sps_form == SpsForm::eddy_laplacian);
}

template <class K>
Index adami(const Config& c, const physics::Tait& eos, const ParticleView& v,
            physics::Prepared& pr, const NeighbourList& nl, bool parallel) {
  return boundaries::adami_walls(K(c), eos, c.gravity[0], c.gravity[1],
                                 c.wall_pressure == WallPressureKind::adami,
                                 c.no_slip == NoSlipKind::adami, v, pr, nl, parallel);
}

using Table = std::map<Combination, PairPasses>;

template <class K, class D, class V, class P>
void add(Table& t) {
  t[Combination{K::kind, D::kind, V::kind, P::kind}] =
      PairPasses{&rates<K, D, V, P>, &sps<K>, &adami<K>, &flux<K, V, P>};
}

// The full product of the lists: every (K, D, V, P).
template <class K, class D, class V, class... P>
void add_p(Table& t, List<P...>) { (add<K, D, V, P>(t), ...); }
template <class K, class D, class... V>
void add_v(Table& t, List<V...>) { (add_p<K, D, V>(t, Pressures{}), ...); }
template <class K, class... D>
void add_d(Table& t, List<D...>) { (add_v<K, D>(t, Viscosities{}), ...); }
template <class... K>
void add_k(Table& t, List<K...>) { (add_d<K>(t, Diffusions{}), ...); }

const Table& table() {
  static const Table t = [] {
    Table m;
    add_k(m, Kernels{});
    return m;
  }();
  return t;
}

}  // namespace

bool Combination::operator<(const Combination& o) const {
  return std::tie(kernel, diffusion, viscosity, pressure) <
         std::tie(o.kernel, o.diffusion, o.viscosity, o.pressure);
}

std::string Combination::name() const {
  return std::string(to_string(kernel)) + "/" + to_string(diffusion) + "/" +
         viscosity::to_string(viscosity) + "/" + to_string(pressure);
}

Combination combination_of(const Config& c) {
  const bool turb = c.turbulence != TurbulenceKind::none;
  viscosity::Policy v = viscosity::Policy::none;
  switch (c.viscosity) {
    case ViscosityKind::none: v = viscosity::Policy::none; break;
    case ViscosityKind::laminar:
      v = !turb ? viscosity::Policy::laminar
                : (c.sps_form == SpsForm::eddy_laplacian ? viscosity::Policy::laminar_eddy
                                                         : viscosity::Policy::laminar_sps);
      break;
    case ViscosityKind::artificial: v = viscosity::Policy::artificial; break;
  }
  if (turb && c.viscosity != ViscosityKind::laminar) {
    throw std::invalid_argument(
        std::string("unsupported effect combination: viscosity = '") + to_string(c.viscosity) +
        "' with turbulence = '" + to_string(c.turbulence) +
        "'; a turbulence model needs viscosity = 'laminar' (the SPS stress is added to the "
        "laminar term)");
  }
  return Combination{c.kernel, c.diffusion, v, c.pressure_form};
}

std::string combination_name(const Config& c) { return combination_of(c).name(); }

std::vector<std::string> supported_combinations() {
  std::vector<std::string> out;
  for (const auto& [k, passes] : table()) {
    (void)passes;
    out.push_back(k.name());
  }
  return out;
}

const PairPasses& find(const Config& c) {
  const Combination key = combination_of(c);
  const auto it = table().find(key);
  if (it == table().end()) {
    std::string msg = "unsupported effect combination '" + key.name() +
                      "' (kernel/diffusion/viscosity/pressure_form); supported:";
    for (const auto& s : supported_combinations()) msg += " " + s;
    throw std::invalid_argument(msg);
  }
  return it->second;
}

}  // namespace sphflume::pipeline
