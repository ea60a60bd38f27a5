// bench_step: wall-clock cost of full Simulation::step() calls (neighbour search/sort, two
// rates evaluations, integrator, periodic wrap) on a periodic free-surface channel.
//
// Scene: a lattice of fluid of depth H = 25 dp on 3 layers of DBC wall particles (bed top at
// y = 0), periodic in x, driven by gravity (g sin(theta), -g cos(theta)) with slope
// s = tan(theta) = 0.002. The spacing is --dp (default 0.004 m) and the channel length is
// chosen so that fluid + wall particles ~ the requested N (DualSPHysics' own benchmark
// geometry, 5 cm deep and 1 m long, is --dp 0.002 --particles 14000). Density is hydrostatic, c0 = 10 sqrt(g H),
// and the fluid starts with a small 1/7-power-law velocity profile (U = 0.05 m/s at the
// surface) so that the shear terms and the SPS strain rate see non-zero gradients.
//
// Output: one JSON line on stdout per run (see print_json). Diagnostics go to stderr.
//
//   bench_step [--particles N] [--threads T] [--steps S] [--warmup W] [--repeats R]
//              [--dp DP] [--h-over-dp X] [--delta D] [--integrator symplectic|predictor_corrector]
//              [--diffusion none|molteni|fourtakas] [--viscosity none|laminar|artificial]
//              [--turbulence none|smagorinsky|mixing_length] [--wall-pressure dbc|adami]
//              [--no-slip prescribed|adami] [--sps-update current|lagged]
//              [--sps-form stress|eddy_laplacian]
#include <sphflume/simulation.hpp>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <unistd.h>

namespace {

using sphflume::Index;
using sphflume::Real;

struct Options {
  Index particles = 100000;
  int threads = 0;  // 0: leave the OpenMP default
  Index steps = 20;
  Index warmup = 3;
  int repeats = 3;
  Real dp = 0.004;
  Real h_over_dp = 1.5;
  Real delta = 0.1;
  std::string integrator = "symplectic";
  std::string diffusion = "fourtakas";
  std::string viscosity = "laminar";
  std::string turbulence = "none";
  std::string wall_pressure = "dbc";
  std::string no_slip = "prescribed";
  std::string sps_update = "current";
  std::string pair_loop = "symmetric";
  std::string sps_form = "stress";
  bool adaptive_threads = true;  // the engine's run-time thread count (thread_governor.hpp)
  bool list_reuse = true;        // Config::list_reuse: the neighbour list kept across steps
  Real list_skin = sphflume::Config{}.list_skin;  // in units of h
  Real surface_velocity = 0.05;  // m/s, of the initial 1/7-power profile
  Real cfl = sphflume::Config{}.cfl;
};

[[noreturn]] void usage(const std::string& msg) {
  std::cerr << "bench_step: " << msg << "\n"
            << "usage: bench_step [--particles N] [--threads T] [--steps S] [--warmup W]\n"
            << "                  [--repeats R] [--dp DP] [--h-over-dp X] [--delta D]\n"
            << "                  [--integrator symplectic|predictor_corrector]\n"
            << "                  [--diffusion none|molteni|fourtakas]\n"
            << "                  [--viscosity none|laminar|artificial]\n"
            << "                  [--turbulence none|smagorinsky|mixing_length]\n"
            << "                  [--wall-pressure dbc|adami] [--no-slip prescribed|adami]\n"
            << "                  [--sps-update current|lagged] [--pair-loop gather|symmetric]\n"
            << "                  [--sps-form stress|eddy_laplacian]\n"
            << "                  [--adaptive-threads on|off]  (default on, as the engine runs:\n"
            << "                   fewer threads while that is measured to be faster)\n"
            << "                  [--list-reuse on|off] (default on, as the engine runs: the\n"
            << "                   neighbour list kept while its skin covers a step)\n"
            << "                  [--list-skin S] (in h; default the engine's)\n"
            << "                  [--surface-velocity U] (m/s, default 0.05; a flume's is ~0.4)\n"
            << "                  [--cfl C] (default the engine's; the flume cases run 0.4)\n";
  std::exit(2);
}

Index parse_int(const std::string& key, const std::string& s, Index min) {
  std::size_t pos = 0;
  long long v = 0;
  try {
    v = std::stoll(s, &pos);
  } catch (const std::exception&) {
    usage(key + " needs an integer, got '" + s + "'");
  }
  if (pos != s.size() || v < min)
    usage(key + " needs an integer >= " + std::to_string(min) + ", got '" + s + "'");
  return static_cast<Index>(v);
}

Real parse_real(const std::string& key, const std::string& s) {
  std::size_t pos = 0;
  double v = 0;
  try {
    v = std::stod(s, &pos);
  } catch (const std::exception&) {
    usage(key + " needs a number, got '" + s + "'");
  }
  if (pos != s.size() || !std::isfinite(v)) usage(key + " needs a finite number, got '" + s + "'");
  return v;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string key = argv[i];
    if (key == "-h" || key == "--help") usage("help");
    if (i + 1 >= argc) usage(key + " needs a value");
    const std::string val = argv[++i];
    if (key == "--particles") o.particles = parse_int(key, val, 1);
    else if (key == "--threads") o.threads = static_cast<int>(parse_int(key, val, 1));
    else if (key == "--steps") o.steps = parse_int(key, val, 1);
    else if (key == "--warmup") o.warmup = parse_int(key, val, 0);
    else if (key == "--repeats") o.repeats = static_cast<int>(parse_int(key, val, 1));
    else if (key == "--h-over-dp") o.h_over_dp = parse_real(key, val);
    else if (key == "--dp") o.dp = parse_real(key, val);
    else if (key == "--delta") o.delta = parse_real(key, val);
    else if (key == "--integrator") o.integrator = val;
    else if (key == "--diffusion") o.diffusion = val;
    else if (key == "--viscosity") o.viscosity = val;
    else if (key == "--turbulence") o.turbulence = val;
    else if (key == "--wall-pressure") o.wall_pressure = val;
    else if (key == "--no-slip") o.no_slip = val;
    else if (key == "--sps-update") o.sps_update = val;
    else if (key == "--sps-form") o.sps_form = val;
    else if (key == "--pair-loop") o.pair_loop = val;
    else if (key == "--adaptive-threads") {
      if (val != "on" && val != "off")
        usage("--adaptive-threads needs on or off, got '" + val + "'");
      o.adaptive_threads = val == "on";
    }
    else if (key == "--list-reuse") {
      if (val != "on" && val != "off") usage("--list-reuse needs on or off, got '" + val + "'");
      o.list_reuse = val == "on";
    }
    else if (key == "--list-skin") o.list_skin = parse_real(key, val);
    else if (key == "--surface-velocity") o.surface_velocity = parse_real(key, val);
    else if (key == "--cfl") o.cfl = parse_real(key, val);
    else usage("unknown option " + key);
  }
  return o;
}

constexpr int kDepthRows = 25;  // H = 25 dp
constexpr int kWallLayers = 3;
constexpr Real kSlope = 0.002;  // s = tan(theta)
constexpr Real kG = 9.81;
constexpr Real kRho0 = 1000;
constexpr Real kGamma = 7;

struct Scene {
  sphflume::Config cfg;
  sphflume::ParticleInit init;
  Index fluid = 0;
  Index columns = 0;
  Real length = 0;
};

Scene build_scene(const Options& o) {
  Scene s;
  sphflume::Config& c = s.cfg;
  sphflume::from_string("integrator", o.integrator, c.integrator);
  sphflume::from_string("diffusion", o.diffusion, c.diffusion);
  sphflume::from_string("viscosity", o.viscosity, c.viscosity);
  sphflume::from_string("turbulence", o.turbulence, c.turbulence);
  sphflume::from_string("wall_pressure", o.wall_pressure, c.wall_pressure);
  sphflume::from_string("no_slip", o.no_slip, c.no_slip);
  if (o.sps_update != "current" && o.sps_update != "lagged")
    usage("--sps-update must be current or lagged, got " + o.sps_update);
  c.sps_lagged = o.sps_update == "lagged";
  sphflume::from_string("sps_form", o.sps_form, c.sps_form);
  if (o.pair_loop != "gather" && o.pair_loop != "symmetric")
    usage("--pair-loop must be gather or symmetric, got " + o.pair_loop);
  c.symmetric_pairs = o.pair_loop == "symmetric";

  if (!(o.dp > 0)) usage("--dp must be positive");
  const Real dp = o.dp;
  const Real depth = kDepthRows * dp;
  const Real theta = std::atan(kSlope);
  const Real gx = kG * std::sin(theta), gy = -kG * std::cos(theta);
  c.kernel = sphflume::KernelKind::wendland_c2;
  c.dp = dp;
  c.h = o.h_over_dp * dp;
  c.rho0 = kRho0;
  c.gamma = kGamma;
  c.c0 = 10 * std::sqrt(kG * depth);
  c.gravity = {gx, gy};
  c.delta = o.delta;
  c.list_reuse = o.list_reuse;
  c.list_skin = o.list_skin;
  c.cfl = o.cfl;
  c.depth = depth;
  c.bed_y = 0;
  c.periodic_x = true;

  // Columns of (25 fluid + 3 wall) particles; the period must hold >= 3 cells of size 2h.
  const Index per_column = kDepthRows + kWallLayers;
  const Index min_columns = static_cast<Index>(std::ceil(3 * 2 * c.h / dp)) + 1;
  s.columns = std::max(min_columns, static_cast<Index>(std::llround(
                                        static_cast<double>(o.particles) / per_column)));
  s.length = static_cast<Real>(s.columns) * dp;
  c.x_min = 0;
  c.x_max = s.length;

  const Real b = c.tait_b();
  const Real g_n = -gy;  // g cos(theta)
  auto hydro = [&](Real y) {
    const Real p = kRho0 * g_n * std::max(depth - y, Real(0));
    return kRho0 * std::pow(1 + p / b, 1 / kGamma);
  };
  const Index n = s.columns * per_column;
  sphflume::ParticleInit& in = s.init;
  in.position.reserve(2 * n);
  in.velocity.reserve(2 * n);
  in.density.reserve(n);
  in.mass.assign(n, kRho0 * dp * dp);
  in.wall_velocity.assign(2 * n, 0);
  in.kind.reserve(n);
  for (int j = 0; j < kDepthRows; ++j) {
    const Real y = (j + Real(0.5)) * dp;
    const Real u = o.surface_velocity * std::pow(y / depth, Real(1) / 7);
    for (Index i = 0; i < s.columns; ++i) {
      in.position.push_back((static_cast<Real>(i) + Real(0.5)) * dp);
      in.position.push_back(y);
      in.velocity.push_back(u);
      in.velocity.push_back(0);
      in.density.push_back(hydro(y));
      in.kind.push_back(0);
    }
  }
  s.fluid = static_cast<Index>(in.kind.size());
  for (int j = 0; j < kWallLayers; ++j) {
    const Real y = -(j + Real(0.5)) * dp;
    for (Index i = 0; i < s.columns; ++i) {
      in.position.push_back((static_cast<Real>(i) + Real(0.5)) * dp);
      in.position.push_back(y);
      in.velocity.push_back(0);
      in.velocity.push_back(0);
      in.density.push_back(hydro(y));
      in.kind.push_back(1);
    }
  }
  return s;
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') out += '\\';
    out += ch;
  }
  return out + "\"";
}

std::string num(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t m = v.size() / 2;
  return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

bool state_finite(sphflume::Simulation& sim) {
  const sphflume::ParticleView v = sim.particles().view();
  for (Index i = 0; i < v.n; ++i) {
    if (!std::isfinite(v.pos[2 * i]) || !std::isfinite(v.pos[2 * i + 1]) ||
        !std::isfinite(v.vel[2 * i]) || !std::isfinite(v.vel[2 * i + 1]) ||
        !std::isfinite(v.rho[i]))
      return false;
  }
  return true;
}

int run(const Options& o) {
#if defined(SPHFLUME_HAVE_OPENMP)
  if (o.threads > 0) omp_set_num_threads(o.threads);
  const int threads = omp_get_max_threads();
#else
  if (o.threads > 1)
    std::cerr << "bench_step: built without OpenMP, --threads " << o.threads << " ignored\n";
  const int threads = 1;
#endif

  Scene scene = build_scene(o);
  const auto tb0 = std::chrono::steady_clock::now();
  sphflume::Simulation sim(scene.cfg, scene.init);
  const auto tb1 = std::chrono::steady_clock::now();
  scene.init = sphflume::ParticleInit{};  // free the copy
  sim.set_adaptive_threads(o.adaptive_threads);
  const Index n = sim.particles().size();

  // The run as a user sees it: warm-up included (a run's first steps carry the thread
  // governor's first windows, on a busy core at the OpenMP maximum).
  const auto tr0 = std::chrono::steady_clock::now();
  for (Index k = 0; k < o.warmup; ++k) sim.step();
  sim.reset_counters();
  const Index builds_before = sim.list_builds();

  std::vector<double> per_step;
  double total_seconds = 0;
  for (int r = 0; r < o.repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    for (Index k = 0; k < o.steps; ++k) sim.step();
    const auto t1 = std::chrono::steady_clock::now();
    const double sec = std::chrono::duration<double>(t1 - t0).count();
    total_seconds += sec;
    per_step.push_back(sec / static_cast<double>(o.steps));
  }
  const double run_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - tr0).count();
  const double med = median(per_step);
  std::ostringstream blocks;  // seconds per step of each timed block, in order
  for (std::size_t k = 0; k < per_step.size(); ++k) blocks << (k ? ", " : "") << num(per_step[k]);
  const auto& gov = sim.thread_governor();
  std::ostringstream team_steps;  // steps at each team size, warm-up included
  for (std::size_t t = 1; t < gov.steps_at().size(); ++t)
    team_steps << (t > 1 ? ", " : "") << gov.steps_at()[t];
  const bool finite = state_finite(sim);

  const auto& all = sim.counters().all();
  double neighbours = 0;
  if (auto it = all.find("pair_forces"); it != all.end() && it->second.calls > 0)
    neighbours = static_cast<double>(it->second.pairs) / static_cast<double>(it->second.calls) /
                 static_cast<double>(n);

  // Stage fractions of the timed wall time (all repeats); "other" is the untimed remainder
  // (stage bookkeeping, clock update).
  std::vector<std::string> names;
  for (const auto& s : sim.stage_names())
    if (std::find(names.begin(), names.end(), s) == names.end()) names.push_back(s);
  std::ostringstream stages;
  double accounted = 0;
  bool first = true;
  for (const auto& s : names) {
    auto it = all.find(s);
    const double sec = it != all.end() ? it->second.seconds : 0;
    accounted += sec;
    stages << (first ? "" : ", ") << json_string(s) << ": " << num(sec / total_seconds);
    first = false;
  }
  stages << (first ? "" : ", ") << "\"other\": "
         << num(std::max(0.0, total_seconds - accounted) / total_seconds);

  const sphflume::Config& c = sim.config();
  const Index timed_builds = sim.list_builds() - builds_before;
  std::ostringstream j;
  j << "{\"particles\": " << n << ", \"fluid\": " << scene.fluid << ", \"threads\": " << threads
    << ", \"h_over_dp\": " << num(c.h / c.dp)
    << ", \"integrator\": " << json_string(sphflume::to_string(c.integrator))
    << ", \"effects\": {\"kernel\": " << json_string(sphflume::to_string(c.kernel))
    << ", \"diffusion\": " << json_string(sphflume::to_string(c.diffusion))
    << ", \"delta\": " << num(c.delta)
    << ", \"viscosity\": " << json_string(sphflume::to_string(c.viscosity))
    << ", \"turbulence\": " << json_string(sphflume::to_string(c.turbulence))
    << ", \"wall_pressure\": " << json_string(sphflume::to_string(c.wall_pressure))
    << ", \"no_slip\": " << json_string(sphflume::to_string(c.no_slip))
    << ", \"sps_update\": " << json_string(c.sps_lagged ? "lagged" : "current")
    << ", \"pair_loop\": " << json_string(c.symmetric_pairs ? "symmetric" : "gather")
    << ", \"sps_form\": " << json_string(sphflume::to_string(c.sps_form))
    << ", \"pressure_form\": " << json_string(sphflume::to_string(c.pressure_form)) << "}"
    << ", \"combination\": " << json_string(sim.combination())
    << ", \"neighbours_per_particle\": " << num(neighbours)
    << ", \"force_evaluations_per_step\": 2"
    << ", \"ns_per_particle_step\": " << num(med / static_cast<double>(n) * 1e9)
    << ", \"particle_steps_per_second\": " << num(static_cast<double>(n) / med)
    << ", \"median_seconds_per_step\": " << num(med)
    << ", \"min_seconds_per_step\": " << num(*std::min_element(per_step.begin(), per_step.end()))
    << ", \"max_seconds_per_step\": " << num(*std::max_element(per_step.begin(), per_step.end()))
    << ", \"block_seconds_per_step\": [" << blocks.str() << "]"
    << ", \"run_seconds\": " << num(run_seconds)
    << ", \"repeats\": " << o.repeats << ", \"steps\": " << o.steps
    << ", \"warmup\": " << o.warmup << ", \"dp\": " << num(c.dp)
    << ", \"depth\": " << num(c.depth) << ", \"length\": " << num(scene.length)
    << ", \"dt\": " << num(sim.dt())
    << ", \"omp_wait_policy\": " << json_string(std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : "")
    << ", \"gomp_spincount\": " << json_string(std::getenv("GOMP_SPINCOUNT") ? std::getenv("GOMP_SPINCOUNT") : "")
    << ", \"list_refreshes\": " << sim.list_refreshes()
    << ", \"list_reuse\": " << (c.list_reuse ? "true" : "false")
    << ", \"list_skin\": " << num(c.list_skin)
    << ", \"surface_velocity\": " << num(o.surface_velocity) << ", \"cfl\": " << num(c.cfl)
    << ", \"list_builds_timed\": " << timed_builds
    << ", \"steps_per_list_build\": "
    << num(static_cast<double>(o.steps * o.repeats) / std::max<Index>(1, timed_builds))
    << ", \"adaptive_threads\": " << (sim.adaptive_threads() ? "true" : "false")
    << ", \"steps_at_threads\": [" << team_steps.str() << "]"
    << ", \"thread_probes\": " << gov.probes() << ", \"thread_switches\": " << gov.switches()
    << ", \"setup_seconds\": " << num(std::chrono::duration<double>(tb1 - tb0).count())
    << ", \"state_finite\": " << (finite ? "true" : "false")
    << ", \"stage_seconds_fraction\": {" << stages.str() << "}}";
  std::cout << j.str() << std::endl;
  if (!finite) {
    std::cerr << "bench_step: the state became non-finite during the run\n";
    return 3;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // The engine's wait policy, as the Python package sets it (python/sphflume/__init__.py;
  // README, Step cost): OpenMP threads that wait at a barrier spin for GOMP_SPINCOUNT = 3000
  // (some 30 us), then sleep, so that a busy second core does not stall every parallel region.
  // The OpenMP runtime reads both when it loads, so the benchmark sets them and starts itself
  // again. Either one set by the caller wins, and one set alone is not completed by the other.
  if (std::getenv("OMP_WAIT_POLICY") == nullptr) {
    if (std::getenv("GOMP_SPINCOUNT") == nullptr) setenv("GOMP_SPINCOUNT", "3000", 1);
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);
    std::cerr << "bench_step: could not restart with OMP_WAIT_POLICY=PASSIVE; continuing\n";
  }
  try {
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::cerr << "bench_step: " << e.what() << "\n";
    return 1;
  }
}
