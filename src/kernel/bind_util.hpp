// The argument checks the bindings share: float64 inputs of a known size, writeable
// C-contiguous outputs written in place, robots across the fleet's pool.
#pragma once

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <string>
#include <vector>

#include "fleet.hpp"
#include "laws.hpp"
#include "loop.hpp"

namespace lagcons {
namespace py = pybind11;

namespace bind {

using In = py::array_t<double, py::array::c_style | py::array::forcecast>;
using InInt = py::array_t<long long, py::array::c_style | py::array::forcecast>;

inline const double* in_ptr(const In& a, py::ssize_t size, const char* name) {
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) +
                                " values, got " + std::to_string(a.size()));
  return a.data();
}

// a float64, C-contiguous, writeable array of `size` values (written in place)
inline double* out_ptr(py::array& a, py::ssize_t size, const char* name) {
  if (!a.dtype().is(py::dtype::of<double>()) || !(a.flags() & py::array::c_style) ||
      !a.writeable())
    throw std::invalid_argument(std::string(name) +
                                ": expected a writeable, C-contiguous float64 array");
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) +
                                " values, got " + std::to_string(a.size()));
  return static_cast<double*>(a.mutable_data());
}

template <class F>
void each_robot(FleetModel& f, F& fn) {
  f.for_robots([](void* ctx, long i, int tid) { (*static_cast<F*>(ctx))(i, tid); }, &fn);
}

inline py::array_t<double> zeros(std::vector<py::ssize_t> shape) {
  py::array_t<double> out(shape);
  std::fill(out.mutable_data(), out.mutable_data() + out.size(), 0.0);
  return out;
}

// The recorder's arrays (lagcons.sim.recorder.Recorder), held for a run
struct RecordArrays {
  py::array t, q, v, tau, y, x, g;
  std::vector<py::array> outputs;
  Record rec;
};

inline std::shared_ptr<RecordArrays> make_record(const ClosedLoop& loop, py::array t, py::array q,
                                          py::array v, py::array tau, py::array y, py::array x,
                                          py::array g, std::vector<py::array> outputs, long k) {
  auto r = std::make_shared<RecordArrays>();
  const py::ssize_t cap = t.size();
  r->rec.capacity = static_cast<long>(cap);
  r->rec.t = out_ptr(t, cap, "t");
  r->rec.q = out_ptr(q, cap * loop.nm, "q");
  r->rec.v = out_ptr(v, cap * loop.nm, "v");
  r->rec.tau = out_ptr(tau, cap * loop.nm, "tau");
  r->rec.y = out_ptr(y, cap * loop.n * loop.k, "y");
  r->rec.x = out_ptr(x, cap * (loop.size - 2 * loop.nm), "x");
  if (!g.dtype().is(py::dtype::of<long long>()) || !g.writeable() || g.size() != cap)
    throw std::invalid_argument("g: expected a writeable int64 array of the recorder's capacity");
  r->rec.g = static_cast<long long*>(g.mutable_data());
  std::vector<long> widths = loop.law()->output_widths;
  if (loop.messages.active()) widths.push_back(loop.messages.max_in * loop.k);  // 'received'
  if (outputs.size() != widths.size())
    throw std::invalid_argument("outputs: expected " + std::to_string(widths.size()) + " arrays");
  for (size_t o = 0; o < outputs.size(); ++o)
    r->rec.outputs.push_back(out_ptr(outputs[o], cap * loop.n * widths[o], "an output"));
  r->rec.k = k;
  r->t = t, r->q = q, r->v = v, r->tau = tau, r->y = y, r->x = x, r->g = g;
  r->outputs = std::move(outputs);
  return r;
}

}  // namespace bind

}  // namespace lagcons
