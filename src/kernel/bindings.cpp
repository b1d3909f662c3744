// lagcons._kernel: the Python face of the kernel (pybind11). It checks sizes, names every
// argument, releases the GIL around the numerics, and turns Python callables (external
// torque, initial history, delay functions, signal checks) into the loop's hooks; the
// numerics are in fleet.cpp (physics), laws.hpp and loop.cpp. The bindings themselves are
// in bind_fleet.hpp and bind_loop.hpp (one translation unit: pybind11's headers are heavy).
#include "bind_fleet.hpp"
#include "bind_loop.hpp"

PYBIND11_MODULE(_kernel, mod) {
  mod.doc() = "lagcons's compiled kernel: a fleet's physics and the shipped laws' closed loops";
  mod.attr("PINOCCHIO_VERSION") = lagcons::pinocchio_version();
  lagcons::bind_fleet(mod);
  lagcons::bind_loop(mod);
}
