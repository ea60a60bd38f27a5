// The resolved set of effects and constants of one simulation.
//
// Every option is a word in the case file; the enums below are their C++ names. validate()
// refuses inconsistent or non-physical values with std::invalid_argument (a ValueError in
// Python) whose message names the key, the value and what is allowed.
#pragma once

#include <sphflume/core/real.hpp>

#include <array>
#include <string>
#include <vector>

namespace sphflume {

enum class KernelKind { wendland_c2, cubic_spline };
enum class DiffusionKind { none, molteni, fourtakas };
enum class ViscosityKind { none, laminar, artificial };
enum class TurbulenceKind { none, smagorinsky, mixing_length, gotoh };
enum class PressureForm { over_rho_squared, over_rho_product };
enum class WallPressureKind { dbc, adami };
enum class NoSlipKind { prescribed, adami };
enum class IntegratorKind { predictor_corrector, symplectic };
// How the bed transmits its shear (boundaries/wall_function.hpp): the paper's ghost velocity in
// the pair terms, or the law of the wall applied as a force with those pair terms off.
enum class BedModel { ghost_velocity, wall_function };
// How the wall function makes the bed transmit its stress: through the bed particles' ghost
// velocity, set per node by the wall function, or as a force with the bed's shear terms off.
enum class WallFunctionForm { ghost_velocity, force };
// How the SPS momentum term is formed (physics/viscosity.hpp): the divergence of the stress
// tau (Dalrymple & Rogers 2006, DualSPHysics, the paper), or the eddy viscosity in the
// laminar term's compact operator.
enum class SpsForm { stress, eddy_laplacian };

struct Config {
  // Kernel
  KernelKind kernel = KernelKind::wendland_c2;
  Real h = 0;        // smoothing length [m]; support radius is 2h
  Real dp = 0;       // initial particle spacing [m] (for SPS filter width and checks)
  // Fluid and equation of state (physics.md §4.3)
  Real rho0 = 1000;  // kg/m^3
  Real c0 = 0;       // reference sound speed [m/s]
  Real gamma = 7;
  Real nu0 = 1e-6;   // kinematic viscosity [m^2/s]
  std::array<Real, 2> gravity{0, -9.81};  // body force per unit mass [m/s^2]
  // Effects
  DiffusionKind diffusion = DiffusionKind::fourtakas;
  Real delta = 0.1;
  ViscosityKind viscosity = ViscosityKind::laminar;
  Real alpha = 0.01;  // Monaghan artificial viscosity coefficient
  TurbulenceKind turbulence = TurbulenceKind::none;
  Real cs = 0.12;     // Smagorinsky constant
  Real ci = 0.0066;   // Yoshizawa isotropic constant
  Real sps_dl = 0;    // SPS filter width [m]; 0 means dp
  Real kappa = 0.41;
  Real coles_pi = 0;  // wake strength in the mixing length
  // When the SPS stress is computed (pipeline/pair_loop.hpp). false: a strain-rate pass over
  // the pairs before each force evaluation, tau from the same state. true: the force pass also
  // sums the velocity gradient and gives each particle the tau of the next evaluation, which
  // then uses the tau of the previous one (half a time step old); one pair pass fewer per
  // evaluation, as in DualSPHysics.
  bool sps_lagged = false;
  // The force pass (pipeline/pair_loop.hpp). false: every particle gathers over all its
  // neighbours, each pair evaluated twice. true (default): each fluid pair evaluated once and
  // its terms added to both particles, in coloured tasks (bitwise the same for any thread
  // count); the two agree to round-off.
  bool symmetric_pairs = true;
  SpsForm sps_form = SpsForm::stress;
  Real depth = 0;     // flow depth H [m] (mixing length, buffers)
  Real bed_y = 0;     // y of the numerical bed (top of the bed particles' reach) [m]
  Real log_offset = 0;  // Delta y: reference bed lies this far below bed_y [m]
  PressureForm pressure_form = PressureForm::over_rho_product;
  // Walls
  WallPressureKind wall_pressure = WallPressureKind::dbc;
  NoSlipKind no_slip = NoSlipKind::prescribed;
  bool clamp_wall_density = true;  // DBC: wall density never below rho0
  // Time averaging of the bed particles' state (paper §3.3: near-bed turbulence makes it
  // noisy): with DBC, each step the wall density relaxes to its exponential running mean over
  // this time scale [s]; 0 = off.
  Real wall_average_time = 0;
  bool wall_force = false;  // record each fluid particle's acceleration due to walls
  // Bed model (boundaries/wall_function.hpp). The wall function's lengths are in metres.
  BedModel bed = BedModel::ghost_velocity;
  Real roughness = 0;               // ks [m]
  Real wall_function_height = 0;    // reference height y_r above bed_y [m]
  Real wall_function_band = 0;      // half-width of the reference band [m]; 0 means dp
  Real wall_function_spacing = 0;   // streamwise node spacing [m]
  Real wall_function_filter = 0.1;  // time constant of the reference velocity's filter [s]
  Real wall_function_offset = 0;    // Delta y of the wall function's law of the wall [m]
  WallFunctionForm wall_function_form = WallFunctionForm::ghost_velocity;
  Real wall_function_response = 0.2;  // ghost form: response time T_c of the nodes' u_g [s]
  // Time integration (physics.md §9)
  IntegratorKind integrator = IntegratorKind::symplectic;
  Real cfl = 0.2;
  Real fixed_dt = 0;  // > 0: constant step instead of Monaghan & Kos
  Real eta2_factor = 0.01;  // eta^2 = eta2_factor h^2 (diffusion, artificial viscosity, time
                            // step; the laminar term needs none, viscosity.hpp)
  // Loops run on all OpenMP threads only from this many particles on. Below it a step is a few
  // hundred microseconds and each of its ~10 barriers can wait a whole scheduler slice when
  // another process holds a core: measured on this 2-core machine under load, a 375-particle
  // flume ran 16x slower on 2 threads than on 1. Results do not depend on it (gather-only
  // loops, static schedule).
  Index min_parallel_particles = 5000;
  // Neighbour list (neighbours/neighbour_list.hpp, Simulation::search). The list holds the
  // pairs within 2h + list_skin h. With list_reuse it is kept from step to step while no
  // particle has moved more than half the skin since it was built (Verlet 1967), which saves
  // the sort and the list build of most steps; off, every step sorts and builds it, as before.
  // The kept list's pairs beyond 2h add exact zeros. Results depend on the list (the order
  // of each sum), not on the thread count.
  Real list_skin = 0.1;
  bool list_reuse = true;
  // Domain
  bool periodic_x = false;
  Real x_min = 0, x_max = 0;  // periodic period, or the flume's recycling extent with buffers
  // Inflow/outflow buffers (physics.md §6.4)
  bool buffers = false;
  Real buffer_width = 0;     // [m]
  Real buffer_velocity = 0;  // U_buf [m/s]
  // The bed keeps the buffers' hydrostatic state this far past the inflow buffer [m]
  // (boundaries/buffers.hpp); 0: under the buffers and beyond the ends only.
  Real buffer_bed_hold = 0;
  // Shape of the buffers' velocity over the depth: u(y) = U_buf f(y - bed_y), f sampled at
  // N equally spaced heights from 0 to depth (linear between samples, held beyond them).
  // Empty: the paper's uniform plug, f = 1.
  std::vector<Real> buffer_profile;

  void validate() const;  // throws std::invalid_argument
  Real sps_filter() const { return sps_dl > 0 ? sps_dl : dp; }
  Real eta2() const { return eta2_factor * h * h; }
  Real tait_b() const { return c0 * c0 * rho0 / gamma; }
  Real support() const { return 2 * h; }
};

// Names of enum values as they appear in case files.
const char* to_string(KernelKind);
const char* to_string(DiffusionKind);
const char* to_string(ViscosityKind);
const char* to_string(TurbulenceKind);
const char* to_string(PressureForm);
const char* to_string(WallPressureKind);
const char* to_string(NoSlipKind);
const char* to_string(IntegratorKind);
const char* to_string(BedModel);
const char* to_string(WallFunctionForm);
const char* to_string(SpsForm);
// Parsers; they throw std::invalid_argument listing the allowed words.
void from_string(const std::string& key, const std::string& word, KernelKind&);
void from_string(const std::string& key, const std::string& word, DiffusionKind&);
void from_string(const std::string& key, const std::string& word, ViscosityKind&);
void from_string(const std::string& key, const std::string& word, TurbulenceKind&);
void from_string(const std::string& key, const std::string& word, PressureForm&);
void from_string(const std::string& key, const std::string& word, WallPressureKind&);
void from_string(const std::string& key, const std::string& word, NoSlipKind&);
void from_string(const std::string& key, const std::string& word, IntegratorKind&);
void from_string(const std::string& key, const std::string& word, BedModel&);
void from_string(const std::string& key, const std::string& word, WallFunctionForm&);
void from_string(const std::string& key, const std::string& word, SpsForm&);

}  // namespace sphflume
