// sphflume._core: a thin, private binding of the physics library (design.md §1).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <sphflume/pipeline/dispatch.hpp>

#if defined(SPHFLUME_HAVE_OPENMP)
#include <omp.h>
#endif

namespace py = pybind11;

void register_config(py::module_& m);
void register_simulation(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "sphflume C++ engine (private; use the sphflume package)";
#if defined(SPHFLUME_VERSION)
  m.attr("__version__") = SPHFLUME_VERSION;
#else
  m.attr("__version__") = "unknown";
#endif
#if defined(SPHFLUME_HAVE_OPENMP)
  m.attr("openmp") = true;
#else
  m.attr("openmp") = false;
#endif
  m.def("max_threads", [] {
#if defined(SPHFLUME_HAVE_OPENMP)
    return omp_get_max_threads();
#else
    return 1;
#endif
  }, "Number of OpenMP threads a parallel loop will use.");
  m.def("set_num_threads", [](int n) {
    if (n < 1) throw py::value_error("number of threads must be >= 1, got " + std::to_string(n));
#if defined(SPHFLUME_HAVE_OPENMP)
    omp_set_num_threads(n);
#endif
  }, py::arg("n"), "Set the number of OpenMP threads (no effect without OpenMP).");
  m.def("supported_combinations", &sphflume::pipeline::supported_combinations,
        "Precompiled pair-loop combinations: kernel/diffusion/viscosity/pressure_form.");
  register_config(m);
  register_simulation(m);
}
