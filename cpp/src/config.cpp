#include <sphflume/core/config.hpp>

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace sphflume {
namespace {

template <class E, std::size_t N>
const char* name_of(E e, const std::pair<E, const char*> (&names)[N]) {
  for (const auto& [v, s] : names)
    if (v == e) return s;
  return "?";
}

template <class E, std::size_t N>
void parse(const std::string& key, const std::string& word, E& out,
           const std::pair<E, const char*> (&names)[N]) {
  std::string allowed;
  for (const auto& [v, s] : names) {
    if (word == s) {
      out = v;
      return;
    }
    allowed += std::string(allowed.empty() ? "" : ", ") + "'" + s + "'";
  }
  throw std::invalid_argument(key + " = '" + word + "' is not allowed; choose one of " + allowed);
}

const std::pair<KernelKind, const char*> kKernel[] = {
    {KernelKind::wendland_c2, "wendland_c2"}, {KernelKind::cubic_spline, "cubic_spline"}};
const std::pair<DiffusionKind, const char*> kDiffusion[] = {
    {DiffusionKind::none, "none"},
    {DiffusionKind::molteni, "molteni"},
    {DiffusionKind::fourtakas, "fourtakas"}};
const std::pair<ViscosityKind, const char*> kViscosity[] = {
    {ViscosityKind::none, "none"},
    {ViscosityKind::laminar, "laminar"},
    {ViscosityKind::artificial, "artificial"}};
const std::pair<TurbulenceKind, const char*> kTurbulence[] = {
    {TurbulenceKind::none, "none"},
    {TurbulenceKind::smagorinsky, "smagorinsky"},
    {TurbulenceKind::mixing_length, "mixing_length"},
    {TurbulenceKind::gotoh, "gotoh"}};
const std::pair<PressureForm, const char*> kPressure[] = {
    {PressureForm::over_rho_squared, "over_rho_squared"},
    {PressureForm::over_rho_product, "over_rho_product"}};
const std::pair<WallPressureKind, const char*> kWall[] = {{WallPressureKind::dbc, "dbc"},
                                                          {WallPressureKind::adami, "adami"}};
const std::pair<NoSlipKind, const char*> kNoSlip[] = {{NoSlipKind::prescribed, "prescribed"},
                                                      {NoSlipKind::adami, "adami"}};
const std::pair<IntegratorKind, const char*> kIntegrator[] = {
    {IntegratorKind::predictor_corrector, "predictor_corrector"},
    {IntegratorKind::symplectic, "symplectic"}};
const std::pair<BedModel, const char*> kBed[] = {{BedModel::ghost_velocity, "ghost_velocity"},
                                                 {BedModel::wall_function, "wall_function"}};
const std::pair<WallFunctionForm, const char*> kWallFunctionForm[] = {
    {WallFunctionForm::ghost_velocity, "ghost_velocity"}, {WallFunctionForm::force, "force"}};
const std::pair<SpsForm, const char*> kSpsForm[] = {{SpsForm::stress, "stress"},
                                                    {SpsForm::eddy_laplacian, "eddy_laplacian"}};

void require(bool ok, const std::string& key, Real value, const std::string& allowed) {
  if (ok) return;
  std::ostringstream s;
  s << key << " = " << value << " is not allowed: " << allowed;
  throw std::invalid_argument(s.str());
}

}  // namespace

const char* to_string(KernelKind e) { return name_of(e, kKernel); }
const char* to_string(DiffusionKind e) { return name_of(e, kDiffusion); }
const char* to_string(ViscosityKind e) { return name_of(e, kViscosity); }
const char* to_string(TurbulenceKind e) { return name_of(e, kTurbulence); }
const char* to_string(PressureForm e) { return name_of(e, kPressure); }
const char* to_string(WallPressureKind e) { return name_of(e, kWall); }
const char* to_string(NoSlipKind e) { return name_of(e, kNoSlip); }
const char* to_string(IntegratorKind e) { return name_of(e, kIntegrator); }
const char* to_string(BedModel e) { return name_of(e, kBed); }
const char* to_string(WallFunctionForm e) { return name_of(e, kWallFunctionForm); }
const char* to_string(SpsForm e) { return name_of(e, kSpsForm); }
void from_string(const std::string& k, const std::string& w, KernelKind& e) { parse(k, w, e, kKernel); }
void from_string(const std::string& k, const std::string& w, DiffusionKind& e) { parse(k, w, e, kDiffusion); }
void from_string(const std::string& k, const std::string& w, ViscosityKind& e) { parse(k, w, e, kViscosity); }
void from_string(const std::string& k, const std::string& w, TurbulenceKind& e) { parse(k, w, e, kTurbulence); }
void from_string(const std::string& k, const std::string& w, PressureForm& e) { parse(k, w, e, kPressure); }
void from_string(const std::string& k, const std::string& w, WallPressureKind& e) { parse(k, w, e, kWall); }
void from_string(const std::string& k, const std::string& w, NoSlipKind& e) { parse(k, w, e, kNoSlip); }
void from_string(const std::string& k, const std::string& w, IntegratorKind& e) { parse(k, w, e, kIntegrator); }
void from_string(const std::string& k, const std::string& w, BedModel& e) { parse(k, w, e, kBed); }
void from_string(const std::string& k, const std::string& w, WallFunctionForm& e) { parse(k, w, e, kWallFunctionForm); }
void from_string(const std::string& k, const std::string& w, SpsForm& e) { parse(k, w, e, kSpsForm); }

void Config::validate() const {
  auto finite = [](Real x) { return std::isfinite(x); };
  require(finite(h) && h > 0, "h", h, "the smoothing length must be a positive finite number [m]");
  require(finite(dp) && dp > 0, "dp", dp, "the particle spacing must be positive [m]");
  require(h >= 0.9 * dp && h <= 3 * dp, "h", h,
          "h/dp must lie in [0.9, 3] (default 1.5); dp = " + std::to_string(dp));
  require(finite(rho0) && rho0 > 0, "rho0", rho0, "must be positive [kg/m^3]");
  require(finite(c0) && c0 > 0, "c0", c0, "the sound speed must be positive [m/s]");
  require(finite(gamma) && gamma >= 1, "gamma", gamma, "must be >= 1");
  require(finite(nu0) && nu0 >= 0, "nu0", nu0, "must be >= 0 [m^2/s]");
  require(finite(gravity[0]) && finite(gravity[1]), "gravity", gravity[0], "must be finite");
  require(finite(delta) && delta >= 0 && delta <= 1, "delta", delta, "must lie in [0, 1]");
  require(finite(alpha) && alpha >= 0, "alpha", alpha, "must be >= 0");
  require(finite(cs) && cs >= 0, "cs", cs, "must be >= 0");
  require(finite(ci) && ci >= 0, "ci", ci, "must be >= 0");
  require(finite(sps_dl) && sps_dl >= 0, "sps_dl", sps_dl, "must be >= 0 (0 means dp)");
  require(finite(kappa) && kappa > 0, "kappa", kappa, "must be positive");
  require(finite(coles_pi) && coles_pi >= 0 && coles_pi <= 1, "coles_pi", coles_pi,
          "must lie in [0, 1]");
  require(finite(log_offset) && log_offset >= 0, "log_offset", log_offset, "must be >= 0 [m]");
  require(finite(bed_y), "bed_y", bed_y, "must be finite");
  require(finite(cfl) && cfl > 0 && cfl <= 1, "cfl", cfl, "must lie in (0, 1]");
  require(finite(fixed_dt) && fixed_dt >= 0, "fixed_dt", fixed_dt, "must be >= 0 (0: variable)");
  require(finite(wall_average_time) && wall_average_time >= 0, "wall_average_time",
          wall_average_time, "must be >= 0 [s] (0: off)");
  require(wall_average_time == 0 || wall_pressure == WallPressureKind::dbc, "wall_average_time",
          wall_average_time, "time averaging applies to DBC walls (wall_pressure = 'dbc')");
  require(finite(eta2_factor) && eta2_factor > 0, "eta2_factor", eta2_factor, "must be positive");
  require(finite(list_skin) && list_skin >= 0 && list_skin <= 1, "list_skin", list_skin,
          "must lie in [0, 1] (the neighbour list's skin in units of h)");
  if (turbulence == TurbulenceKind::mixing_length || buffers) {
    require(finite(depth) && depth > 0, "depth", depth,
            "a mixing-length model or buffers need the flow depth H > 0 [m]");
  }
  if (periodic_x || buffers) {
    require(finite(x_min) && finite(x_max) && x_max > x_min, "x_max", x_max,
            "x_max must exceed x_min = " + std::to_string(x_min));
  }
  if (bed == BedModel::wall_function) {
    require(periodic_x || buffers, "bed", 0,
            "'wall_function' needs the flume's streamwise extent: periodic_x or buffers");
    require(wall_pressure == WallPressureKind::dbc && no_slip == NoSlipKind::prescribed, "bed", 0,
            "'wall_function' replaces the bed's shear terms; it needs wall_pressure = 'dbc' and "
            "no_slip = 'prescribed'");
    require(finite(roughness) && roughness > 0, "roughness", roughness,
            "the wall function needs the roughness height ks > 0 [m]");
    require(finite(depth) && depth > 0, "depth", depth, "the wall function needs the depth H > 0 [m]");
    require(finite(wall_function_height) && wall_function_height > 0 &&
                wall_function_height < depth,
            "wall_function_height", wall_function_height,
            "the reference height must lie inside the flow, 0 < y_r < H = " + std::to_string(depth));
    require(finite(wall_function_band) && wall_function_band >= 0 &&
                wall_function_band < wall_function_height,
            "wall_function_band", wall_function_band,
            "the reference band's half-width must be >= 0 (0: dp) and below the reference height");
    const Real band = wall_function_band > 0 ? wall_function_band : dp;
    require(band < wall_function_height, "wall_function_height", wall_function_height,
            "the reference band must lie above the bed: y_r must exceed the band's half-width " +
                std::to_string(band) + " m");
    require(wall_function_height + band <= depth, "wall_function_band", band,
            "the reference band must lie inside the flow: y_r + b <= H = " + std::to_string(depth));
    require(finite(wall_function_spacing) && wall_function_spacing > 0, "wall_function_spacing",
            wall_function_spacing, "the node spacing must be positive [m]");
    require(finite(wall_function_filter) && wall_function_filter >= 0, "wall_function_filter",
            wall_function_filter, "must be >= 0 [s] (0: no filter)");
    require(finite(wall_function_offset) && wall_function_offset >= 0, "wall_function_offset",
            wall_function_offset, "must be >= 0 [m]");
    require(finite(wall_function_response) && wall_function_response > 0,
            "wall_function_response", wall_function_response, "must be positive [s]");
  }
  if (periodic_x && buffers) {
    throw std::invalid_argument(
        "periodic_x = true with buffers = true: choose one flume mode (the buffers recycle "
        "particles themselves and the seam is not periodic)");
  }
  if (buffers) {
    require(finite(buffer_width) && buffer_width >= 2 * h - 1e-12 * h, "buffer_width",
            buffer_width, "buffers must be at least the kernel support 2h = " +
                              std::to_string(2 * h) + " m wide");
    require(finite(buffer_velocity), "buffer_velocity", buffer_velocity, "must be finite");
    require(finite(buffer_bed_hold) && buffer_bed_hold >= 0 &&
                buffer_bed_hold <= x_max - x_min - 2 * buffer_width,
            "buffer_bed_hold", buffer_bed_hold,
            "must lie in [0, the length between the buffers] [m]");
    if (buffer_profile.size() == 1) {
      throw std::invalid_argument("buffer_profile: give at least 2 samples over the depth "
                                  "(or none for the uniform plug)");
    }
    for (Real f : buffer_profile) {
      require(finite(f) && f >= 0, "buffer_profile", f, "samples must be finite and >= 0");
    }
  }
}

}  // namespace sphflume
