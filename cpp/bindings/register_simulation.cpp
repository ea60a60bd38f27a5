#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <sphflume/simulation.hpp>

#include <string>

namespace py = pybind11;
using sphflume::Index;
using sphflume::Real;
using sphflume::Simulation;

namespace {

using RealArray = py::array_t<Real, py::array::c_style | py::array::forcecast>;
using IntArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

std::vector<Real> take(const py::object& obj, py::ssize_t n, py::ssize_t comps, const char* name) {
  RealArray a = RealArray::ensure(obj);
  if (!a) throw py::value_error(std::string(name) + " must be an array of numbers");
  const bool ok = comps == 1 ? (a.ndim() == 1 && a.shape(0) == n)
                             : (a.ndim() == 2 && a.shape(0) == n && a.shape(1) == comps);
  if (!ok) {
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(n) +
                          (comps == 1 ? ",)" : ", " + std::to_string(comps) + ")"));
  }
  return std::vector<Real>(a.data(), a.data() + n * comps);
}

// Fields a caller may change between steps are writable views: the state (position,
// velocity, density, pressure, mass, wall_velocity, ...). kind and id, and the fields each
// step recomputes before it reads them (rates, integrator copies, SPS stress), are read-only:
// a write into them would be lost or would break the engine's bookkeeping. `writable` lifts
// that for restoring a saved state (Simulation.set_state).
py::array field_view(Simulation& sim, const std::string& name, py::handle owner, bool writable) {
  auto& f = sim.particles().fields;
  const auto n = static_cast<py::ssize_t>(sim.particles().size());
  if (!f.has(name)) {
    std::string names;
    for (const auto& r : f.real_fields()) names += " " + r.name;
    for (const auto& r : f.int_fields()) names += " " + r.name;
    throw py::value_error("no field '" + name + "'; fields:" + names);
  }
  py::array out;
  bool state = false, found = false;
  for (auto& r : f.real_fields()) {
    if (r.name != name) continue;
    found = true;
    state = r.state;
    if (r.components == 1) {
      out = py::array_t<Real>({n}, {sizeof(Real)}, r.data.data(), owner);
    } else {
      const auto c = static_cast<py::ssize_t>(r.components);
      out = py::array_t<Real>({n, c}, {static_cast<py::ssize_t>(sizeof(Real)) * c,
                                       static_cast<py::ssize_t>(sizeof(Real))},
                              r.data.data(), owner);
    }
  }
  if (!found) {
    auto& i = f.integer(name);
    out = py::array_t<std::int64_t>({n}, {sizeof(std::int64_t)}, i.data.data(), owner);
  }
  if (!(state || writable)) out.attr("flags").attr("writeable") = false;
  return out;
}

}  // namespace

void register_simulation(py::module_& m) {
  py::class_<Simulation>(m, "Simulation", "C++ simulation; use sphflume.Simulation.")
      .def(py::init([](const sphflume::Config& cfg, const py::object& position,
                       const py::object& velocity, const py::object& density,
                       const py::object& mass, const py::object& kind,
                       const py::object& wall_velocity) {
             RealArray pos = RealArray::ensure(position);
             if (!pos || pos.ndim() != 2 || pos.shape(1) != 2)
               throw py::value_error("position must be an (N, 2) array");
             const py::ssize_t n = pos.shape(0);
             sphflume::ParticleInit init;
             init.position = take(position, n, 2, "position");
             init.velocity = take(velocity, n, 2, "velocity");
             init.density = take(density, n, 1, "density");
             init.mass = take(mass, n, 1, "mass");
             IntArray k = IntArray::ensure(kind);
             if (!k || k.ndim() != 1 || k.shape(0) != n)
               throw py::value_error("kind must have shape (" + std::to_string(n) + ",)");
             init.kind.assign(k.data(), k.data() + n);
             if (!wall_velocity.is_none())
               init.wall_velocity = take(wall_velocity, n, 2, "wall_velocity");
             return new Simulation(cfg, init);
           }),
           py::arg("config"), py::arg("position"), py::arg("velocity"), py::arg("density"),
           py::arg("mass"), py::arg("kind"), py::arg("wall_velocity") = py::none())
      .def("step", [](Simulation& s, Index n) {
             if (n < 0) throw py::value_error("number of steps must be >= 0");
             py::gil_scoped_release release;
             for (Index i = 0; i < n; ++i) s.step();
           }, py::arg("n") = 1)
      .def("advance", [](Simulation& s, Real until, Index max_steps) {
             py::gil_scoped_release release;
             return s.advance(until, max_steps);
           }, py::arg("until"), py::arg("max_steps") = -1,
           "Step until time >= until (or max_steps steps); returns the steps taken.")
      .def("evaluate_rates_now", &Simulation::evaluate_rates_now,
           py::call_guard<py::gil_scoped_release>())
      .def("field", [](py::object self, const std::string& name, bool writable) {
             // A writable view may change kinds: the next search rebuilds the kept
             // neighbour list from list_origin instead of trusting it.
             if (writable) self.cast<Simulation&>().invalidate_list();
             return field_view(self.cast<Simulation&>(), name, self, writable);
           }, py::arg("name"), py::arg("writable") = false,
           "Zero-copy NumPy view of a particle field; kind, id and the fields recomputed "
           "every step are read-only unless writable = True.")
      .def("field_names", [](Simulation& s) {
             std::vector<std::string> out;
             for (const auto& r : s.particles().fields.real_fields()) out.push_back(r.name);
             for (const auto& r : s.particles().fields.int_fields()) out.push_back(r.name);
             return out;
           })
      .def("field_info", [](Simulation& s) {
             py::dict d;
             for (const auto& r : s.particles().fields.real_fields())
               d[py::str(r.name)] = py::make_tuple(r.components, r.units, r.output);
             for (const auto& r : s.particles().fields.int_fields())
               d[py::str(r.name)] = py::make_tuple(1, r.units, r.output);
             return d;
           })
      .def_property_readonly("time", &Simulation::time)
      .def_property_readonly("dt", &Simulation::dt)
      .def_property_readonly("initial_dt", &Simulation::initial_dt)
      .def_property_readonly("step_count", &Simulation::step_count)
      .def_property_readonly("size", [](Simulation& s) { return s.particles().size(); })
      .def("set_clock", &Simulation::set_clock, py::arg("time"), py::arg("steps"), py::arg("dt0"))
      .def("stable_dt", &Simulation::stable_dt)
      .def("set_buffer_velocity", &Simulation::set_buffer_velocity, py::arg("u"),
           "Set U_buf of the inflow/outflow buffers [m/s] (buffers mode only).")
      .def_property_readonly("buffer_velocity", [](const Simulation& s) -> py::object {
             if (!s.has_buffers()) return py::none();
             return py::float_(s.buffer_velocity());
           }, "U_buf of the inflow/outflow buffers [m/s]; None without buffers.")
      .def_property_readonly("has_wall_function", &Simulation::has_wall_function)
      .def("wall_function_state", &Simulation::wall_function_state,
           "The wall function's filtered reference velocities (one per node) and its start flag.")
      .def("set_wall_function_state", &Simulation::set_wall_function_state, py::arg("state"),
           "Restore wall_function_state() (checkpoints).")
      .def("wall_function_nodes", [](const Simulation& s) -> py::object {
             if (!s.has_wall_function()) return py::none();
             const auto& w = s.wall_function();
             py::dict d;
             d["x"] = w.node_x();
             d["velocity"] = w.node_velocity();
             d["friction_velocity"] = w.node_friction_velocity();
             d["stress"] = w.node_stress();
             if (w.ghost_form()) {
               d["ghost_velocity"] = w.node_ghost_velocity();
               d["transmitted_stress"] = w.node_transmitted_stress();
             }
             return std::move(d);
           }, "Per node of the wall function: x [m], filtered reference velocity [m/s], "
              "u_tau [m/s], law-of-the-wall bed stress [Pa], and in the ghost form u_g [m/s] "
              "and the filtered stress the bed transmits [Pa]; None without a wall function.")
      .def_property_readonly("list_builds", &Simulation::list_builds,
                             "searches that sorted the particles and built the neighbour "
                             "list (with Config.list_reuse, only when the kept list no longer "
                             "covered a step)")
      .def_property_readonly("list_refreshes", &Simulation::list_refreshes,
           "Neighbour-list rebuilds before a half step (the skin bound failed).")
      .def_property("adaptive_threads", &Simulation::adaptive_threads,
           &Simulation::set_adaptive_threads,
           "Run-time thread count (on by default): a step runs on at most the OpenMP "
           "maximum, on fewer while that is measured to be faster (a busy core). Results are "
           "the same either way.")
      .def("thread_use", [](const Simulation& s) {
             const auto& g = s.thread_governor();
             py::dict d;
             d["steps_at"] = g.steps_at();
             d["probes"] = g.probes();
             d["switches"] = g.switches();
             d["others"] = g.others();
             return d;
           }, "The run-time thread count's record: steps at each team size (index = "
              "threads), probes, switches kept, other processes' load in the last window "
              "[cores] (-1 unknown).")
      .def("shear_flux", &Simulation::shear_flux, py::arg("edges"), py::arg("x_lo"),
           py::arg("x_hi"), py::call_guard<py::gil_scoped_release>(),
           "Streamwise pair force across each horizontal plane y = edges[k] [N/m].")
      .def("stage_names", &Simulation::stage_names)
      .def("combination", &Simulation::combination)
      .def("reset_counters", &Simulation::reset_counters)
      .def("counters", [](Simulation& s) {
             py::dict d;
             for (const auto& [name, c] : s.counters().all()) {
               py::dict e;
               e["calls"] = c.calls;
               e["pairs"] = c.pairs;
               e["seconds"] = c.seconds;
               d[py::str(name)] = e;
             }
             return d;
           });
}
