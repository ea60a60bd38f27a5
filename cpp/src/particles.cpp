#include <sphflume/core/particles.hpp>

#include <stdexcept>

namespace sphflume {

RealField& FieldRegistry::add_real(const std::string& name, int components,
                                   const std::string& units, bool output, bool state) {
  for (auto& f : reals_) {
    if (f.name == name) {
      if (f.components != components)
        throw std::invalid_argument("field '" + name + "' re-registered with another shape");
      return f;
    }
  }
  RealField f{name, units, components, output, state, {}};
  f.data.assign(static_cast<std::size_t>(size_ * components), Real(0));
  reals_.push_back(std::move(f));
  return reals_.back();
}

IntField& FieldRegistry::add_int(const std::string& name, const std::string& units, bool output) {
  for (auto& f : ints_)
    if (f.name == name) return f;
  IntField f{name, units, output, {}};
  f.data.assign(static_cast<std::size_t>(size_), 0);
  ints_.push_back(std::move(f));
  return ints_.back();
}

bool FieldRegistry::has(const std::string& name) const {
  for (const auto& f : reals_)
    if (f.name == name) return true;
  for (const auto& f : ints_)
    if (f.name == name) return true;
  return false;
}

RealField& FieldRegistry::real(const std::string& name) {
  for (auto& f : reals_)
    if (f.name == name) return f;
  throw std::invalid_argument("no real field named '" + name + "'");
}
const RealField& FieldRegistry::real(const std::string& name) const {
  return const_cast<FieldRegistry*>(this)->real(name);
}
IntField& FieldRegistry::integer(const std::string& name) {
  for (auto& f : ints_)
    if (f.name == name) return f;
  throw std::invalid_argument("no integer field named '" + name + "'");
}
const IntField& FieldRegistry::integer(const std::string& name) const {
  return const_cast<FieldRegistry*>(this)->integer(name);
}

void FieldRegistry::resize(Index n) {
  size_ = n;
  for (auto& f : reals_) f.data.resize(static_cast<std::size_t>(n * f.components), Real(0));
  for (auto& f : ints_) f.data.resize(static_cast<std::size_t>(n), 0);
}

void FieldRegistry::permute(const std::vector<Index>& order, [[maybe_unused]] bool parallel) {
  const auto n = static_cast<std::size_t>(size_);
  std::size_t width = 0;  // reals per particle over all state fields
  for (const auto& f : reals_)
    if (f.state) width += static_cast<std::size_t>(f.components);
  scratch_real_.resize(width * n);
  scratch_int_.resize(ints_.size() * n);
  Real* sr = scratch_real_.data();
  std::int64_t* si = scratch_int_.data();
  // One parallel region, two passes: copy every state field into the scratch block, then
  // gather it back in the new order (one barrier between them).
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp parallel if (parallel)
#endif
  {
    std::size_t off = 0;
    for (auto& f : reals_) {
      if (!f.state) continue;
      const std::size_t len = n * static_cast<std::size_t>(f.components);
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) nowait
#endif
      for (std::size_t i = 0; i < len; ++i) sr[off + i] = f.data[i];
      off += len;
    }
    for (std::size_t k = 0; k < ints_.size(); ++k) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) nowait
#endif
      for (std::size_t i = 0; i < n; ++i) si[k * n + i] = ints_[k].data[i];
    }
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp barrier
#endif
    off = 0;
    for (auto& f : reals_) {
      if (!f.state) continue;
      const auto c = static_cast<std::size_t>(f.components);
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) nowait
#endif
      for (std::size_t i = 0; i < n; ++i) {
        const auto src = static_cast<std::size_t>(order[i]);
        for (std::size_t k = 0; k < c; ++k) f.data[i * c + k] = sr[off + src * c + k];
      }
      off += n * c;
    }
    for (std::size_t k = 0; k < ints_.size(); ++k) {
#if defined(SPHFLUME_HAVE_OPENMP)
#pragma omp for schedule(static) nowait
#endif
      for (std::size_t i = 0; i < n; ++i)
        ints_[k].data[i] = si[k * n + static_cast<std::size_t>(order[i])];
    }
  }
}

ParticleView Particles::view() {
  ParticleView v;
  v.n = fields.size();
  auto opt = [&](const char* name) -> Real* {
    return fields.has(name) ? fields.real(name).data.data() : nullptr;
  };
  v.pos = opt("position");
  v.vel = opt("velocity");
  v.rho = opt("density");
  v.p = opt("pressure");
  v.mass = opt("mass");
  v.wall_vel = opt("wall_velocity");
  v.shear_vel = opt("shear_velocity");
  if (v.shear_vel == nullptr) v.shear_vel = v.wall_vel;
  v.acc = opt("acceleration");
  v.wall_acc = opt("wall_acceleration");
  v.drho = opt("density_rate");
  v.visc_dt = opt("visc_dt");
  v.pos_n = opt("position_n");
  v.vel_n = opt("velocity_n");
  v.rho_n = opt("density_n");
  v.sps = opt("sps_stress");
  v.nu_t = opt("eddy_viscosity");
  v.sps_next = opt("sps_stress_next");
  v.nu_t_lagged = opt("eddy_viscosity_lagged");
  v.kind = fields.integer("kind").data.data();
  v.id = fields.integer("id").data.data();
  return v;
}

}  // namespace sphflume
