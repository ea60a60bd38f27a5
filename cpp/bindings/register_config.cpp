#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <sphflume/core/config.hpp>
#include <sphflume/pipeline/dispatch.hpp>

#include <cmath>
#include <map>
#include <string>
#include <vector>

namespace py = pybind11;
using sphflume::Config;
using sphflume::Real;

namespace {

// The words of an enum key, in the enum's order (to_string gives "?" past the last value).
template <class E>
std::vector<std::string> words_of() {
  std::vector<std::string> out;
  for (int i = 0;; ++i) {
    const std::string w = sphflume::to_string(static_cast<E>(i));
    if (w == "?") break;
    out.push_back(w);
  }
  return out;
}

std::map<std::string, std::vector<std::string>>& enum_words() {
  static std::map<std::string, std::vector<std::string>> words;
  return words;
}

template <class E>
void enum_property(py::class_<Config>& c, std::vector<std::string>& keys, const char* name,
                   E Config::*member) {
  keys.emplace_back(name);
  enum_words()[name] = words_of<E>();
  c.def_property(
      name, [member](const Config& self) { return std::string(sphflume::to_string(self.*member)); },
      [member, name](Config& self, const std::string& word) {
        sphflume::from_string(name, word, self.*member);
      });
}

void real_property(py::class_<Config>& c, std::vector<std::string>& keys, const char* name,
                   Real Config::*member) {
  keys.emplace_back(name);
  c.def_property(
      name, [member](const Config& self) { return self.*member; },
      [member, name](Config& self, py::object value) {
        if (py::isinstance<py::bool_>(value) ||
            !(py::isinstance<py::float_>(value) || py::isinstance<py::int_>(value))) {
          throw py::value_error(std::string(name) + " must be a number, got " +
                                std::string(py::str(py::repr(value))));
        }
        self.*member = value.cast<Real>();
      });
}

void index_property(py::class_<Config>& c, std::vector<std::string>& keys, const char* name,
                    sphflume::Index Config::*member) {
  keys.emplace_back(name);
  c.def_property(
      name, [member](const Config& self) { return self.*member; },
      [member, name](Config& self, py::object value) {
        if (py::isinstance<py::bool_>(value) || !py::isinstance<py::int_>(value) ||
            value.cast<long long>() < 0)
          throw py::value_error(std::string(name) + " must be an integer >= 0, got " +
                                std::string(py::str(py::repr(value))));
        self.*member = value.cast<sphflume::Index>();
      });
}

void bool_property(py::class_<Config>& c, std::vector<std::string>& keys, const char* name,
                   bool Config::*member) {
  keys.emplace_back(name);
  c.def_property(
      name, [member](const Config& self) { return self.*member; },
      [member, name](Config& self, py::object value) {
        if (!py::isinstance<py::bool_>(value))
          throw py::value_error(std::string(name) + " must be true or false, got " +
                                std::string(py::str(py::repr(value))));
        self.*member = value.cast<bool>();
      });
}

}  // namespace

void register_config(py::module_& m) {
  py::class_<Config> c(m, "Config", "Resolved effects and constants of one simulation.");
  c.def(py::init<>());
  static std::vector<std::string> keys;
  keys.clear();
  enum_property(c, keys, "kernel", &Config::kernel);
  real_property(c, keys, "h", &Config::h);
  real_property(c, keys, "dp", &Config::dp);
  real_property(c, keys, "rho0", &Config::rho0);
  real_property(c, keys, "c0", &Config::c0);
  real_property(c, keys, "gamma", &Config::gamma);
  real_property(c, keys, "nu0", &Config::nu0);
  keys.emplace_back("gravity");
  c.def_property(
      "gravity", [](const Config& s) { return std::vector<Real>{s.gravity[0], s.gravity[1]}; },
      [](Config& s, const std::vector<Real>& g) {
        if (g.size() != 2) throw py::value_error("gravity must have 2 components (gx, gy)");
        s.gravity = {g[0], g[1]};
      });
  enum_property(c, keys, "diffusion", &Config::diffusion);
  real_property(c, keys, "delta", &Config::delta);
  enum_property(c, keys, "viscosity", &Config::viscosity);
  real_property(c, keys, "alpha", &Config::alpha);
  enum_property(c, keys, "turbulence", &Config::turbulence);
  real_property(c, keys, "cs", &Config::cs);
  real_property(c, keys, "ci", &Config::ci);
  real_property(c, keys, "sps_dl", &Config::sps_dl);
  real_property(c, keys, "kappa", &Config::kappa);
  real_property(c, keys, "coles_pi", &Config::coles_pi);
  real_property(c, keys, "depth", &Config::depth);
  real_property(c, keys, "bed_y", &Config::bed_y);
  real_property(c, keys, "log_offset", &Config::log_offset);
  enum_property(c, keys, "pressure_form", &Config::pressure_form);
  enum_property(c, keys, "wall_pressure", &Config::wall_pressure);
  enum_property(c, keys, "no_slip", &Config::no_slip);
  bool_property(c, keys, "clamp_wall_density", &Config::clamp_wall_density);
  bool_property(c, keys, "sps_lagged", &Config::sps_lagged);
  bool_property(c, keys, "symmetric_pairs", &Config::symmetric_pairs);
  enum_property(c, keys, "sps_form", &Config::sps_form);
  real_property(c, keys, "wall_average_time", &Config::wall_average_time);
  bool_property(c, keys, "wall_force", &Config::wall_force);
  enum_property(c, keys, "bed", &Config::bed);
  real_property(c, keys, "roughness", &Config::roughness);
  real_property(c, keys, "wall_function_height", &Config::wall_function_height);
  real_property(c, keys, "wall_function_band", &Config::wall_function_band);
  real_property(c, keys, "wall_function_spacing", &Config::wall_function_spacing);
  real_property(c, keys, "wall_function_filter", &Config::wall_function_filter);
  real_property(c, keys, "wall_function_offset", &Config::wall_function_offset);
  enum_property(c, keys, "wall_function_form", &Config::wall_function_form);
  real_property(c, keys, "wall_function_response", &Config::wall_function_response);
  enum_property(c, keys, "integrator", &Config::integrator);
  real_property(c, keys, "cfl", &Config::cfl);
  real_property(c, keys, "fixed_dt", &Config::fixed_dt);
  real_property(c, keys, "eta2_factor", &Config::eta2_factor);
  index_property(c, keys, "min_parallel_particles", &Config::min_parallel_particles);
  real_property(c, keys, "list_skin", &Config::list_skin);
  bool_property(c, keys, "list_reuse", &Config::list_reuse);
  bool_property(c, keys, "periodic_x", &Config::periodic_x);
  real_property(c, keys, "x_min", &Config::x_min);
  real_property(c, keys, "x_max", &Config::x_max);
  bool_property(c, keys, "buffers", &Config::buffers);
  real_property(c, keys, "buffer_width", &Config::buffer_width);
  real_property(c, keys, "buffer_velocity", &Config::buffer_velocity);
  real_property(c, keys, "buffer_bed_hold", &Config::buffer_bed_hold);
  keys.emplace_back("buffer_profile");
  c.def_property(
      "buffer_profile", [](const Config& s) { return s.buffer_profile; },
      [](Config& s, const std::vector<Real>& f) { s.buffer_profile = f; });
  c.def_static("keys", [] { return keys; }, "Names of all settable keys.");
  c.def_static(
      "choices", [] { return enum_words(); },
      "The allowed words of every enum key: {key: [word, ...]} (e.g. kernel, diffusion).");
  c.def("validate", &Config::validate, "Raise ValueError if the settings are inconsistent.");
  c.def("combination", [](const Config& s) { return sphflume::pipeline::combination_name(s); });
}
