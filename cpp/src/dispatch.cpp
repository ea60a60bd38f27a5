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

template <class K>
K make_kernel(const Config& c) { return K(c.h); }

template <class D>
D make_diffusion(const Config& c) {
  D d{};
  if constexpr (std::is_same_v<D, density_diffusion::Molteni2009>) {
    d.coef = 2 * c.delta * c.h * c.c0;
    d.eta2 = c.eta2();
  } else if constexpr (std::is_same_v<D, density_diffusion::Fourtakas2019>) {
    d.coef = 2 * c.delta * c.h * c.c0;
    d.eta2 = c.eta2();
    d.rho0 = c.rho0;
    d.g_over_b = c.rho0 * std::abs(c.gravity[1]) / c.tait_b();
    d.inv_gamma = 1 / c.gamma;
  }
  return d;
}

template <class K, class V>
V make_viscosity(const Config& c) {
  V v{};
  if constexpr (std::is_same_v<V, viscosity::Laminar>) {
    v.coef = 4 * c.nu0 / viscosity::lattice_second_moment(make_kernel<K>(c), c.dp);
  } else if constexpr (std::is_same_v<V, viscosity::LaminarSps>) {
    v.lam.coef = 4 * c.nu0 / viscosity::lattice_second_moment(make_kernel<K>(c), c.dp);
  } else if constexpr (std::is_same_v<V, viscosity::Artificial>) {
    v.alpha = c.alpha;
    v.c0 = c.c0;
    v.h = c.h;
    v.eta2 = c.eta2();
  }
  return v;
}

template <class K, class D, class V, class P>
RatesResult rates(const Config& c, const ParticleView& v, const CellGrid& grid) {
  PairTerms<K, D, V, P> t{make_kernel<K>(c), make_diffusion<D>(c), make_viscosity<K, V>(c), P{},
                          Vec2(c.gravity[0], c.gravity[1]), c.eta2(),
                          c.wall_pressure == WallPressureKind::dbc,
                          v.n >= c.min_parallel_particles};
  return compute_rates(t, v, grid);
}

template <class K, class D, class V, class P>
void flux(const Config& c, const ParticleView& v, const CellGrid& grid,
          const std::vector<Real>& edges, Real x_lo, Real x_hi, std::vector<Real>& out) {
  PairTerms<K, D, V, P> t{make_kernel<K>(c), make_diffusion<D>(c), make_viscosity<K, V>(c), P{},
                          Vec2(c.gravity[0], c.gravity[1]), c.eta2(), true, false};
  shear_flux(t, v, grid, edges, x_lo, x_hi, out);
}

template <class K>
Index sps(const Config& c, const ParticleView& v, const CellGrid& grid) {
  const turbulence::EddyViscosity eddy(c);
  const Real dl = c.sps_filter();
  return compute_sps_stress(make_kernel<K>(c), eddy, c.ci * dl * dl, v, grid,
                            v.n >= c.min_parallel_particles);
}

using Key = std::tuple<std::string, std::string, std::string, std::string>;

struct Entry {
  RatesFn rates;
  FluxFn flux;
};

template <class K, class D, class V, class P>
void add(std::map<Key, Entry>& m) {
  m[Key{K::name, D::name, V::name, P::name}] = Entry{&rates<K, D, V, P>, &flux<K, D, V, P>};
}
template <class K, class D, class V>
void add_p(std::map<Key, Entry>& m) {
  add<K, D, V, pressure_gradient::OverRhoSquared>(m);
  add<K, D, V, pressure_gradient::OverRhoProduct>(m);
}
template <class K, class D>
void add_v(std::map<Key, Entry>& m) {
  add_p<K, D, viscosity::None>(m);
  add_p<K, D, viscosity::Laminar>(m);
  add_p<K, D, viscosity::Artificial>(m);
  add_p<K, D, viscosity::LaminarSps>(m);
}
template <class K>
void add_d(std::map<Key, Entry>& m) {
  add_v<K, density_diffusion::None>(m);
  add_v<K, density_diffusion::Molteni2009>(m);
  add_v<K, density_diffusion::Fourtakas2019>(m);
}

const std::map<Key, Entry>& table() {
  static const std::map<Key, Entry> t = [] {
    std::map<Key, Entry> m;
    add_d<kernels::WendlandC2>(m);
    add_d<kernels::CubicSpline>(m);
    return m;
  }();
  return t;
}

Key key_of(const Config& c) {
  return Key{to_string(c.kernel), to_string(c.diffusion), viscosity_policy(c),
             to_string(c.pressure_form)};
}

}  // namespace

std::string viscosity_policy(const Config& c) {
  const bool turb = c.turbulence != TurbulenceKind::none;
  switch (c.viscosity) {
    case ViscosityKind::none: return turb ? "" : "none";
    case ViscosityKind::laminar: return turb ? "laminar_sps" : "laminar";
    case ViscosityKind::artificial: return turb ? "" : "artificial";
  }
  return "";
}

std::string combination_name(const Config& c) {
  const Key k = key_of(c);
  return std::get<0>(k) + "/" + std::get<1>(k) + "/" + std::get<2>(k) + "/" + std::get<3>(k);
}

std::vector<std::string> supported_combinations() {
  std::vector<std::string> out;
  for (const auto& [k, fn] : table()) {
    (void)fn;
    out.push_back(std::get<0>(k) + "/" + std::get<1>(k) + "/" + std::get<2>(k) + "/" +
                  std::get<3>(k));
  }
  return out;
}

RatesFn find_rates(const Config& c) {
  if (viscosity_policy(c).empty()) {
    throw std::invalid_argument(
        std::string("unsupported effect combination: viscosity = '") + to_string(c.viscosity) +
        "' with turbulence = '" + to_string(c.turbulence) +
        "'; a turbulence model needs viscosity = 'laminar' (the SPS stress is added to the "
        "laminar term)");
  }
  const auto it = table().find(key_of(c));
  if (it == table().end()) {
    std::string msg = "unsupported effect combination '" + combination_name(c) +
                      "' (kernel/diffusion/viscosity/pressure_form); supported:";
    for (const auto& s : supported_combinations()) msg += " " + s;
    throw std::invalid_argument(msg);
  }
  return it->second.rates;
}

FluxFn find_flux(const Config& c) {
  (void)find_rates(c);  // same checks and message
  return table().find(key_of(c))->second.flux;
}

SpsFn find_sps(const Config& c) {
  if (c.turbulence == TurbulenceKind::none) return nullptr;
  switch (c.kernel) {
    case KernelKind::wendland_c2: return &sps<kernels::WendlandC2>;
    case KernelKind::cubic_spline: return &sps<kernels::CubicSpline>;
  }
  return nullptr;
}

}  // namespace sphflume::pipeline
