// Determinism across OpenMP thread counts (design.md §4): gather-only pair loops with a static
// schedule must give bitwise identical states for 1 and 2 threads.
#include <doctest/doctest.h>

#include <sphflume/simulation.hpp>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

using sphflume::Config;
using sphflume::Real;

namespace {

constexpr Real kDp = 0.005;

// Perturbed random fluid block (40 x 46 = 1840) in a tank: 3 bed layers and 3 layers of side
// walls (for the non-periodic case); ~2000 particles.
sphflume::ParticleInit make_block(bool periodic, std::uint32_t seed, int nx = 40, int ny = 46) {
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<Real> u(-1, 1);
  sphflume::ParticleInit init;
  auto add = [&](Real x, Real y, bool wall) {
    init.position.push_back(x);
    init.position.push_back(y);
    init.velocity.push_back(wall ? 0 : 0.1 * u(gen));
    init.velocity.push_back(wall ? 0 : 0.1 * u(gen));
    init.density.push_back(1000 + 3 * u(gen));
    init.mass.push_back(1000 * kDp * kDp);
    init.wall_velocity.push_back(wall ? -0.025 : 0);
    init.wall_velocity.push_back(0);
    init.kind.push_back(wall ? 1 : 0);
  };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      add((i + 0.5) * kDp + 0.1 * kDp * u(gen), (j + 0.5) * kDp + 0.1 * kDp * u(gen), false);
  const int side = periodic ? 0 : 3;
  for (int k = 0; k < 3; ++k)
    for (int i = -side; i < nx + side; ++i) add((i + 0.5) * kDp, -(k + 0.5) * kDp, true);
  for (int k = 0; k < side; ++k)
    for (int j = 0; j < ny + 5; ++j) {
      add(-(k + 0.5) * kDp, (j + 0.5) * kDp, true);
      add((nx + k + 0.5) * kDp, (j + 0.5) * kDp, true);
    }
  return init;
}

Config make_config(bool periodic, sphflume::IntegratorKind integrator, int nx = 40, int ny = 46) {
  Config c;
  c.min_parallel_particles = 0;  // always threaded: this test is about threads
  c.dp = kDp;
  c.h = 1.5 * kDp;
  c.c0 = 10;
  c.integrator = integrator;
  c.periodic_x = periodic;
  c.x_min = 0;
  c.x_max = nx * kDp;
  if (periodic) {
    // Open-channel-like: laminar + mixing-length SPS, Fourtakas, DBC bed with ghost velocity.
    c.gravity = {0.04, -9.81};
    c.diffusion = sphflume::DiffusionKind::fourtakas;
    c.viscosity = sphflume::ViscosityKind::laminar;
    c.turbulence = sphflume::TurbulenceKind::mixing_length;
    c.depth = ny * kDp;
    c.wall_force = true;
  } else {
    // Tank: artificial viscosity, Molteni, Adami walls, cubic spline.
    c.kernel = sphflume::KernelKind::cubic_spline;
    c.diffusion = sphflume::DiffusionKind::molteni;
    c.viscosity = sphflume::ViscosityKind::artificial;
    c.pressure_form = sphflume::PressureForm::over_rho_squared;
    c.wall_pressure = sphflume::WallPressureKind::adami;
    c.no_slip = sphflume::NoSlipKind::adami;
  }
  return c;
}

void set_threads(int n) {
#if defined(SPHFLUME_HAVE_OPENMP)
  omp_set_num_threads(n);
#else
  (void)n;
#endif
}

template <class A, class B>  // std::vector<Real> or a field's BigVector<Real>
bool bitwise_equal(const A& a, const B& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Real)) == 0;
}

// Every registered real field of two runs bitwise the same, whatever the configuration added.
void check_fields_bitwise(const sphflume::FieldRegistry& f1, const sphflume::FieldRegistry& f2) {
  REQUIRE(f1.real_fields().size() == f2.real_fields().size());
  for (std::size_t k = 0; k < f1.real_fields().size(); ++k) {
    CAPTURE(f1.real_fields()[k].name);
    CHECK(bitwise_equal(f1.real_fields()[k].data, f2.real_fields()[k].data));
  }
}

}  // namespace

TEST_CASE("determinism: a run whose thread count changes at every step is bitwise the fixed run") {
  // The run-time thread count (core/thread_governor.hpp) may change the team between any two
  // steps. A governor told that the machine is always busy, that every probe pays and that
  // probes need no wait changes between 1 and 2 threads every second step.
  Config cfg = make_config(true, sphflume::IntegratorKind::symplectic);
  cfg.symmetric_pairs = true;
  cfg.sps_lagged = true;
  const sphflume::ParticleInit init = make_block(true, 77);
  set_threads(2);
  sphflume::Simulation fixed(cfg, init);
  fixed.set_adaptive_threads(false);
  fixed.advance(1e9, 30);
  sphflume::Simulation changing(cfg, init);
  sphflume::ThreadGovernor::Settings s;
  s.window = 0;
  s.window_steps = 1;
  s.busy_cores = -1;
  s.gain = -1e9;
  s.keep_fewer = 1e9;
  s.fewer_windows = 1;
  s.first_wait = s.longest_wait = 0;
  changing.set_thread_governor(s);
  changing.advance(1e9, 30);
  set_threads(1);
#if defined(SPHFLUME_HAVE_OPENMP)
  const auto& at = changing.thread_governor().steps_at();
  REQUIRE(at.size() == 3);
  CHECK(at[1] >= 12);
  CHECK(at[2] >= 12);
  CHECK(changing.thread_governor().switches() >= 12);  // a switch every second step
#endif
  const auto& f1 = fixed.particles().fields;
  const auto& f2 = changing.particles().fields;
  REQUIRE(f1.real_fields().size() == f2.real_fields().size());
  for (std::size_t k = 0; k < f1.real_fields().size(); ++k) {
    CAPTURE(f1.real_fields()[k].name);
    CHECK(bitwise_equal(f1.real_fields()[k].data, f2.real_fields()[k].data));
  }
  CHECK(fixed.time() == changing.time());
}

TEST_CASE("determinism: 20 steps with 1 and 2 OpenMP threads are bitwise identical") {
#if !defined(SPHFLUME_HAVE_OPENMP)
  MESSAGE("built without OpenMP: the two runs are both serial");
#endif
  // Beds of the periodic case: 0 the ghost velocity, 1 the wall function's ghost form, 2 its
  // force form (serial sums over nodes, a parallel per-particle force); 3 the ghost velocity
  // with the SPS stress lagged (Config::sps_lagged).
  for (int bed : {0, 1, 2, 3}) {
  for (bool periodic : {true, false}) {
    if (!periodic && bed > 0) continue;
    for (auto integ : {sphflume::IntegratorKind::symplectic,
                       sphflume::IntegratorKind::predictor_corrector}) {
    // Both force loops; the symmetric one writes to both particles of a pair, in coloured
    // tasks whose order does not depend on the threads.
    for (bool symmetric : {false, true}) {
      Config cfg = make_config(periodic, integ);
      cfg.symmetric_pairs = symmetric;
      CAPTURE(symmetric);
      CAPTURE(bed);
      cfg.sps_lagged = bed == 3;
      if (bed == 1 || bed == 2) {
        cfg.bed = sphflume::BedModel::wall_function;
        cfg.wall_function_form = bed == 1 ? sphflume::WallFunctionForm::ghost_velocity
                                          : sphflume::WallFunctionForm::force;
        cfg.roughness = 0.002;
        cfg.wall_function_height = 0.5 * cfg.depth;
        cfg.wall_function_band = 0.3 * cfg.depth;
        cfg.wall_function_spacing = 10 * kDp;
      }
      const sphflume::ParticleInit init = make_block(periodic, 4242);
      CAPTURE(periodic);
      const std::string integrator = sphflume::to_string(integ);
      CAPTURE(integrator);
      CHECK(init.kind.size() >= 1800);

      set_threads(1);
#if defined(SPHFLUME_HAVE_OPENMP)
      CHECK(omp_get_max_threads() == 1);
#endif
      sphflume::Simulation one(cfg, init);
      one.advance(1e9, 20);

      set_threads(2);
#if defined(SPHFLUME_HAVE_OPENMP)
      CHECK(omp_get_max_threads() == 2);
#endif
      sphflume::Simulation two(cfg, init);
      two.advance(1e9, 20);
      set_threads(1);

      CHECK(one.step_count() == 20);
      CHECK(two.step_count() == 20);
      CHECK(one.time() > 0);
      const Real t1 = one.time(), t2 = two.time();
      CHECK(std::memcmp(&t1, &t2, sizeof(Real)) == 0);
      CHECK(one.time() == two.time());
      const auto& f1 = one.particles().fields;
      const auto& f2 = two.particles().fields;
      for (const char* name : {"position", "velocity", "density", "pressure", "acceleration",
                               "density_rate", "wall_velocity"}) {
        CAPTURE(name);
        CHECK(bitwise_equal(f1.real(name).data, f2.real(name).data));
      }
      CHECK(f1.integer("id").data == f2.integer("id").data);
      // Every registered field, whatever the configuration added (SPS, shear velocity, ...).
      check_fields_bitwise(f1, f2);
      // The runs did something: particles moved, and the state is finite.
      const auto& pos = f1.real("position").data;
      const auto& id = f1.integer("id").data;
      Real moved = 0;
      bool finite = true;
      for (std::size_t i = 0; i < id.size(); ++i) {
        const auto o = static_cast<std::size_t>(id[i]);
        for (int k = 0; k < 2; ++k) {
          moved = std::max(moved, std::abs(pos[2 * i + k] - init.position[2 * o + k]));
          finite = finite && std::isfinite(pos[2 * i + k]);
        }
      }
      CHECK(finite);
      CHECK(moved > 1e-6);
      if (bed == 1) {  // the nodes' ghost velocities moved, identically
        CHECK(one.wall_function_state() == two.wall_function_state());
        CHECK(one.wall_function().node_ghost_velocity()[0] != -0.025);
      }
    }
    }
  }
  }
}

TEST_CASE("determinism: a long block (tasks of whole columns) steps bitwise the same on 1 and 2 threads") {
  // 160 x 12 fluid particles: 53-55 cell columns, so the symmetric loop's tasks are blocks of
  // whole columns (NeighbourList::build_tasks: 12 blocks periodic, 13 with walls), which run
  // in a wavefront, each block finished as soon as its sums are complete (pair_loop.hpp,
  // symmetric_rates): on one thread in a fixed order, on more in whatever order the waits
  // allow. The sums must be those of colour after colour (bitwise: checked against the
  // engine before the wavefront on a flume through the Python API), whatever the order.
  for (bool periodic : {true, false}) {
    for (bool lagged : {false, true}) {
      Config cfg = make_config(periodic, sphflume::IntegratorKind::symplectic, 160, 12);
      cfg.symmetric_pairs = true;
      if (lagged) {
        cfg.viscosity = sphflume::ViscosityKind::laminar;
        cfg.turbulence = sphflume::TurbulenceKind::mixing_length;
        cfg.sps_lagged = true;
        cfg.depth = 12 * kDp;
      }
      CAPTURE(periodic);
      CAPTURE(lagged);
      const sphflume::ParticleInit init = make_block(periodic, 99, 160, 12);
      set_threads(1);
      sphflume::Simulation one(cfg, init);
      one.advance(1e9, 20);
      const auto& f1 = one.particles().fields;
      // Two threads, and three and five (more threads than cores here): each runs its share
      // of the blocks and takes the others' remaining tasks when its own are done
      // (wavefront_shares), also a share's first task when a thread waits for it.
      for (int team : {2, 3, 5}) {
        CAPTURE(team);
        set_threads(team);
        sphflume::Simulation two(cfg, init);
        two.set_adaptive_threads(false);  // the team throughout, also on a loaded host
        two.advance(1e9, 20);
        set_threads(1);
        check_fields_bitwise(f1, two.particles().fields);
      }
      const auto& pos = f1.real("position").data;
      const auto& id = f1.integer("id").data;
      Real moved = 0;
      for (std::size_t i = 0; i < id.size(); ++i)
        moved = std::max(moved, std::abs(pos[2 * i] - init.position[2 * static_cast<std::size_t>(id[i])]));
      CHECK(moved > 1e-6);
    }
  }
}

TEST_CASE("determinism: the wavefront's walls (run in their blocks' tasks) equal the gather loop's") {
  // The DBC bed's continuity is a gather over each wall's fluid neighbours, the same code in
  // both loops; the wavefront runs each block's walls inside its task (pair_loop.hpp,
  // symmetric_rates), on two threads in whatever order the waits allow (160 x 12 particles,
  // 50 cell columns: 12 blocks of whole columns, two colours). Every wall's rates must be the
  // gather loop's bit for bit, and the bed must have a rate at all. The fluid's wall part of
  // the acceleration (wall_force), which the symmetric task writes itself, must be the gather
  // loop's to round-off (the two sum a row's walls in another order). Without and with the
  // lagged SPS stress: the symmetric loop's sums are four wide without the velocity gradient
  // and eight wide with it.
  for (bool lagged : {false, true}) {
    CAPTURE(lagged);
    Config cfg = make_config(true, sphflume::IntegratorKind::symplectic, 160, 12);
    cfg.depth = 12 * kDp;
    cfg.sps_lagged = lagged;
    const sphflume::ParticleInit init = make_block(true, 5, 160, 12);
    struct Rates {
      std::vector<Real> drho, acc, visc, wall_acc;
    };
    auto rates = [&](bool symmetric) {
      Config c = cfg;
      c.symmetric_pairs = symmetric;
      set_threads(2);
      sphflume::Simulation sim(c, init);
      sim.set_adaptive_threads(false);
      sim.evaluate_rates_now();
      set_threads(1);
      const auto& f = sim.particles().fields;
      const std::size_t n = init.kind.size();
      Rates r{std::vector<Real>(n), std::vector<Real>(2 * n), std::vector<Real>(n),
              std::vector<Real>(2 * n)};
      const auto& id = f.integer("id").data;
      for (std::size_t i = 0; i < id.size(); ++i) {
        const auto k = static_cast<std::size_t>(id[i]);
        r.drho[k] = f.real("density_rate").data[i];
        r.visc[k] = f.real("visc_dt").data[i];
        for (std::size_t d = 0; d < 2; ++d) {
          r.acc[2 * k + d] = f.real("acceleration").data[2 * i + d];
          r.wall_acc[2 * k + d] = f.real("wall_acceleration").data[2 * i + d];
        }
      }
      return r;
    };
    const Rates gather = rates(false), wavefront = rates(true);
    std::size_t differ = 0, moving = 0, walls = 0;
    Real wall_acc_max = 0, wall_acc_diff = 0;
    for (std::size_t i = 0; i < init.kind.size(); ++i) {
      if (init.kind[i] == 0) {
        for (std::size_t d = 0; d < 2; ++d) {
          wall_acc_max = std::max(wall_acc_max, std::abs(gather.wall_acc[2 * i + d]));
          wall_acc_diff = std::max(
              wall_acc_diff, std::abs(gather.wall_acc[2 * i + d] - wavefront.wall_acc[2 * i + d]));
        }
        continue;
      }
      ++walls;
      differ += gather.drho[i] != wavefront.drho[i] ? 1 : 0;
      differ += gather.visc[i] != wavefront.visc[i] ? 1 : 0;
      differ += gather.acc[2 * i] != wavefront.acc[2 * i] ? 1 : 0;
      differ += gather.acc[2 * i + 1] != wavefront.acc[2 * i + 1] ? 1 : 0;
      moving += gather.drho[i] != 0 ? 1 : 0;
    }
    CHECK(walls == 480);
    CHECK(differ == 0);
    CHECK(moving > 100);  // the top bed layer (160 walls) sees the fluid
    CHECK(wall_acc_max > 1);  // the bed's pressure holds the lowest fluid up: order g
    CHECK(wall_acc_diff <= 1e-12 * wall_acc_max);
  }
}

TEST_CASE("determinism: a long block with its list rebuilt over the old order at every half step") {
  // list_skin = 0: the list is built again before every half step from the moved positions
  // over the particles' old order (Simulation::refresh_list_if_needed), so a pair's higher
  // index can lie in the block before its lower index's, and an even block is written by the
  // odd blocks on both sides. The symmetric loop must still finish each particle only after
  // all its terms: bitwise the same on 1 and 2 threads, and the gather loop's flow to
  // round-off. A particle finished early loses terms of order m |grad W| (p / rho^2) per
  // pair, an acceleration of order g, which moves it by ~g dt^2 ~ 1e-7 m per step here; the
  // two loops sum the same terms in another order, which after 20 steps of this flow leaves
  // differences of order 1e-17 m (and 1e-6 m with the early finish this test was written
  // against).
  for (bool periodic : {true, false}) {
    CAPTURE(periodic);
    Config cfg = make_config(periodic, sphflume::IntegratorKind::symplectic, 160, 12);
    cfg.list_skin = 0;
    const sphflume::ParticleInit init = make_block(periodic, 7, 160, 12);
    auto run = [&](bool symmetric, int threads) {
      Config c = cfg;
      c.symmetric_pairs = symmetric;
      set_threads(threads);
      auto sim = std::make_unique<sphflume::Simulation>(c, init);
      sim->set_adaptive_threads(false);  // the thread count asked for, also on a loaded host
      sim->advance(1e9, 20);
      set_threads(1);
      return sim;
    };
    const auto one = run(true, 1), two = run(true, 2), gather = run(false, 1);
    CHECK(one->list_refreshes() >= 20);
    const auto& f1 = one->particles().fields;
    check_fields_bitwise(f1, two->particles().fields);
    // Against the gather loop, particle by particle (by id: both runs sort the same way, but
    // compare by id all the same).
    const auto& fg = gather->particles().fields;
    const auto& p1 = f1.real("position").data;
    const auto& pg = fg.real("position").data;
    const auto& id1 = f1.integer("id").data;
    const auto& idg = fg.integer("id").data;
    std::vector<std::size_t> at(idg.size());
    for (std::size_t i = 0; i < idg.size(); ++i) at[static_cast<std::size_t>(idg[i])] = i;
    Real worst = 0;
    for (std::size_t i = 0; i < id1.size(); ++i) {
      const std::size_t j = at[static_cast<std::size_t>(id1[i])];
      for (int k = 0; k < 2; ++k) worst = std::max(worst, std::abs(p1[2 * i + k] - pg[2 * j + k]));
    }
    CHECK(worst < 1e-10);
  }
}
