// atnet._atnet: the library for Python (the package atnet re-exports it; see python/atnet).
#include "convert.hpp"

#include "atnet/version.hpp"

PYBIND11_MODULE(_atnet, m) {
  namespace py = pybind11;
  m.doc() = "atnet: approximate transformations and their networks (Smith & Cheeseman 1986)";
  m.attr("__version__") = atnet::version();
  py::register_exception<atnet::python::LibraryError>(m, "Error", PyExc_RuntimeError);
  atnet::python::bind_algebra(m);
  atnet::python::bind_network(m);
  atnet::python::bind_recursive(m);
  atnet::python::bind_study(m);
}
