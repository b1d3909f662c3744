// lagcons._kernel: the Python face of the kernel (pybind11). It checks sizes, names every
// argument, releases the GIL around the numerics, and turns Python callables (external
// torque, initial history, signal checks) into the loop's hooks; the numerics are in
// fleet.cpp (physics), laws.hpp and loop.cpp.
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

namespace py = pybind11;
using namespace lagcons;

namespace {

using In = py::array_t<double, py::array::c_style | py::array::forcecast>;
using InInt = py::array_t<long long, py::array::c_style | py::array::forcecast>;

const double* in_ptr(const In& a, py::ssize_t size, const char* name) {
  if (a.size() != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) +
                                " values, got " + std::to_string(a.size()));
  return a.data();
}

// a float64, C-contiguous, writeable array of `size` values (written in place)
double* out_ptr(py::array& a, py::ssize_t size, const char* name) {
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

py::array_t<double> zeros(std::vector<py::ssize_t> shape) {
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

std::shared_ptr<RecordArrays> make_record(const ClosedLoop& loop, py::array t, py::array q,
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
  const auto& widths = loop.law()->output_widths;
  if (outputs.size() != widths.size())
    throw std::invalid_argument("outputs: expected " + std::to_string(widths.size()) + " arrays");
  for (size_t o = 0; o < outputs.size(); ++o)
    r->rec.outputs.push_back(out_ptr(outputs[o], cap * loop.n * widths[o], "an output"));
  r->rec.k = k;
  r->t = t, r->q = q, r->v = v, r->tau = tau, r->y = y, r->x = x, r->g = g;
  r->outputs = std::move(outputs);
  return r;
}

}  // namespace

PYBIND11_MODULE(_kernel, mod) {
  mod.doc() = "lagcons's compiled kernel: a fleet's physics and the shipped laws' closed loops";
  mod.attr("PINOCCHIO_VERSION") = pinocchio_version();

  py::class_<RobotSpec>(mod, "RobotSpec", "What the kernel needs of one robot (fleet.hpp)")
      .def(py::init<>())
      .def_readwrite("model_text", &RobotSpec::model_text)
      .def_readwrite("dof", &RobotSpec::dof)
      .def_readwrite("p", &RobotSpec::p)
      .def_readwrite("theta_offset", &RobotSpec::theta_offset)
      .def_readwrite("columns", &RobotSpec::columns)
      .def_readwrite("n_body", &RobotSpec::n_body)
      .def_readwrite("p_full", &RobotSpec::p_full)
      .def_readwrite("damping_rows", &RobotSpec::damping_rows)
      .def_readwrite("damping_flat", &RobotSpec::damping_flat)
      .def_readwrite("coulomb_rows", &RobotSpec::coulomb_rows)
      .def_readwrite("coulomb_flat", &RobotSpec::coulomb_flat)
      .def_readwrite("armature_rows", &RobotSpec::armature_rows)
      .def_readwrite("armature_flat", &RobotSpec::armature_flat)
      .def_readwrite("term_friction_velocity", &RobotSpec::term_friction_velocity)
      .def_readwrite("plain_q", &RobotSpec::plain_q)
      .def_readwrite("plain_v", &RobotSpec::plain_v)
      .def_readwrite("cos_q", &RobotSpec::cos_q)
      .def_readwrite("sin_q", &RobotSpec::sin_q)
      .def_readwrite("cont_v", &RobotSpec::cont_v)
      .def_readwrite("D", &RobotSpec::D)
      .def_readwrite("Fc", &RobotSpec::Fc)
      .def_readwrite("inv_vf", &RobotSpec::inv_vf)
      .def_readwrite("armature_energy", &RobotSpec::armature_energy)
      .def_readwrite("base_placement", &RobotSpec::base_placement);

  py::class_<FleetModel, std::shared_ptr<FleetModel>>(mod, "FleetModel",
                                                      "A fleet's robots and their physics")
      .def(py::init([](const std::vector<RobotSpec>& robots, long stride) {
             return std::make_shared<FleetModel>(robots, stride);
           }),
           py::arg("robots"), py::arg("stride"))
      .def_readonly("n", &FleetModel::n)
      .def_readonly("m", &FleetModel::m)
      .def_readonly("n_theta", &FleetModel::n_theta)
      .def_property_readonly("threads", &FleetModel::threads)
      .def(
          "set_threads",
          [](FleetModel& f, int slots) {
            py::gil_scoped_release release;
            f.set_threads(slots, true);
          },
          py::arg("threads"))
      .def(
          "slotine_li",
          [](FleetModel& f, const In& q, const In& v, const In& zeta, const In& zeta_dot,
             std::optional<In> theta, std::optional<In> s) {
            const py::ssize_t nm = f.n * f.m;
            const double *pq = in_ptr(q, nm, "q"), *pv = in_ptr(v, nm, "v");
            const double *pz = in_ptr(zeta, nm, "zeta"), *pzd = in_ptr(zeta_dot, nm, "zeta_dot");
            const double* pt = theta ? in_ptr(*theta, f.n_theta, "theta") : nullptr;
            const double* ps = s ? in_ptr(*s, nm, "s") : nullptr;
            py::object yt = py::none(), ys = py::none();
            double *out_t = nullptr, *out_s = nullptr;
            if (pt) {
              auto a = zeros({f.n, f.m});
              out_t = a.mutable_data();
              yt = a;
            }
            if (ps) {
              auto a = zeros({f.n_theta});
              out_s = a.mutable_data();
              ys = a;
            }
            {
              py::gil_scoped_release release;
              const long m = f.m;
              auto job = [&](long i, int tid) {
                const long off = f.theta_offset[static_cast<size_t>(i)];
                f.slotine_li(i, tid, pq + i * m, pv + i * m, pz + i * m, pzd + i * m,
                             pt ? pt + off : nullptr, ps ? ps + i * m : nullptr,
                             out_t ? out_t + i * m : nullptr, out_s ? out_s + off : nullptr);
              };
              each_robot(f, job);
            }
            return py::make_tuple(yt, ys);
          },
          py::arg("q"), py::arg("v"), py::arg("zeta"), py::arg("zeta_dot"),
          py::arg("theta") = py::none(), py::arg("s") = py::none(),
          "(Y theta (n, m) or None, Y^T s (n_theta,) or None)")
      .def(
          "forward_dynamics",
          [](FleetModel& f, const In& q, const In& v, const In& tau, py::object out) {
            const py::ssize_t nm = f.n * f.m;
            const double *pq = in_ptr(q, nm, "q"), *pv = in_ptr(v, nm, "v"),
                         *pt = in_ptr(tau, nm, "tau");
            py::array a = out.is_none() ? py::array(zeros({f.n, f.m})) : out.cast<py::array>();
            double* pa = out_ptr(a, nm, "out");
            {
              py::gil_scoped_release release;
              const long m = f.m;
              auto job = [&](long i, int tid) {
                f.forward_dynamics(i, tid, pq + i * m, pv + i * m, pt + i * m, pa + i * m);
                for (long c = f.dof[static_cast<size_t>(i)]; c < m; ++c) pa[i * m + c] = 0.0;
              };
              each_robot(f, job);
            }
            return a;
          },
          py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("out") = py::none())
      .def(
          "gravity",
          [](FleetModel& f, const In& q) {
            const double* pq = in_ptr(q, f.n * f.m, "q");
            auto out = zeros({f.n, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) { f.gravity(i, tid, pq + i * f.m, po + i * f.m); };
            each_robot(f, job);
            return out;
          },
          py::arg("q"))
      .def(
          "coriolis",
          [](FleetModel& f, const In& q, const In& v) {
            const double *pq = in_ptr(q, f.n * f.m, "q"), *pv = in_ptr(v, f.n * f.m, "v");
            auto out = zeros({f.n, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.coriolis(i, tid, pq + i * f.m, pv + i * f.m, po + i * f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("v"))
      .def(
          "inverse_dynamics",
          [](FleetModel& f, const In& q, const In& v, const In& a) {
            const py::ssize_t nm = f.n * f.m;
            const double *pq = in_ptr(q, nm, "q"), *pv = in_ptr(v, nm, "v"),
                         *pa = in_ptr(a, nm, "a");
            auto out = zeros({f.n, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.inverse_dynamics(i, tid, pq + i * f.m, pv + i * f.m, pa + i * f.m, po + i * f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("v"), py::arg("a"))
      .def(
          "mass_matrix",
          [](FleetModel& f, const In& q) {
            const double* pq = in_ptr(q, f.n * f.m, "q");
            auto out = zeros({f.n, f.m, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.mass_matrix(i, tid, pq + i * f.m, po + i * f.m * f.m, f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"))
      .def(
          "mass_solve",
          [](FleetModel& f, const In& q, const In& b) {
            const double *pq = in_ptr(q, f.n * f.m, "q"), *pb = in_ptr(b, f.n * f.m, "b");
            auto out = zeros({f.n, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.mass_solve(i, tid, pq + i * f.m, pb + i * f.m, po + i * f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("b"))
      .def(
          "kinetic_energy",
          [](FleetModel& f, const In& q, const In& v) {
            const double *pq = in_ptr(q, f.n * f.m, "q"), *pv = in_ptr(v, f.n * f.m, "v");
            auto out = zeros({f.n});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              po[i] = f.kinetic_energy(i, tid, pq + i * f.m, pv + i * f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("v"))
      .def(
          "frame_placements",
          [](FleetModel& f, const In& q, const std::vector<long>& frames) {
            const double* pq = in_ptr(q, f.n * f.m, "q");
            if (static_cast<long>(frames.size()) != f.n)
              throw std::invalid_argument("frames: one frame id per robot");
            auto out = zeros({f.n, 4, 4});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.frame_placement(i, tid, pq + i * f.m, frames[static_cast<size_t>(i)], po + 16 * i);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("frames"))
      .def(
          "frame_jacobians",
          [](FleetModel& f, const In& q, const std::vector<long>& frames) {
            const double* pq = in_ptr(q, f.n * f.m, "q");
            if (static_cast<long>(frames.size()) != f.n)
              throw std::invalid_argument("frames: one frame id per robot");
            auto out = zeros({f.n, 6, f.m});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.frame_jacobian(i, tid, pq + i * f.m, frames[static_cast<size_t>(i)],
                               po + 6 * f.m * i, f.m);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("frames"))
      .def(
          "frame_bias_accelerations",
          [](FleetModel& f, const In& q, const In& v, const std::vector<long>& frames) {
            const double *pq = in_ptr(q, f.n * f.m, "q"), *pv = in_ptr(v, f.n * f.m, "v");
            if (static_cast<long>(frames.size()) != f.n)
              throw std::invalid_argument("frames: one frame id per robot");
            auto out = zeros({f.n, 6});
            double* po = out.mutable_data();
            py::gil_scoped_release release;
            auto job = [&](long i, int tid) {
              f.frame_bias(i, tid, pq + i * f.m, pv + i * f.m, frames[static_cast<size_t>(i)],
                           po + 6 * i);
            };
            each_robot(f, job);
            return out;
          },
          py::arg("q"), py::arg("v"), py::arg("frames"));

  py::class_<Gain>(mod, "Gain", "A per-robot gain: mode 0 g I, 1 diagonal, 2 full")
      .def(py::init([](int mode, double scalar, std::vector<double> values) {
             if (mode < 0 || mode > 2) throw std::invalid_argument("Gain: mode must be 0, 1 or 2");
             return Gain{mode, scalar, std::move(values)};
           }),
           py::arg("mode"), py::arg("scalar"), py::arg("values"));

  py::class_<Law, std::shared_ptr<Law>>(mod, "Law", "A consensus law of the kernel (laws.hpp)")
      .def_readonly("k", &Law::k)
      .def_readonly("n_state", &Law::n_state)
      .def_readonly("output_widths", &Law::output_widths);
  mod.def(
      "dynamic_feedback",
      [](std::shared_ptr<FleetModel> fleet, double alpha, Gain K, Gain Gamma) -> std::shared_ptr<Law> {
        return std::make_shared<DynamicFeedback>(std::move(fleet), alpha, K, Gamma);
      },
      py::arg("fleet"), py::arg("alpha"), py::arg("K"), py::arg("Gamma"));
  mod.def(
      "static_feedback",
      [](std::shared_ptr<FleetModel> fleet, double alpha, Gain K, Gain Gamma) -> std::shared_ptr<Law> {
        return std::make_shared<StaticFeedback>(std::move(fleet), alpha, K, Gamma);
      },
      py::arg("fleet"), py::arg("alpha"), py::arg("K"), py::arg("Gamma"));
  mod.def(
      "pd",
      [](std::shared_ptr<FleetModel> fleet, Gain Kp, Gain Kd,
         std::shared_ptr<FleetModel> gravity) -> std::shared_ptr<Law> {
        return std::make_shared<PD>(std::move(fleet), Kp, Kd, std::move(gravity));
      },
      py::arg("fleet"), py::arg("Kp"), py::arg("Kd"), py::arg("gravity") = nullptr);

  py::class_<RecordArrays, std::shared_ptr<RecordArrays>>(mod, "Record",
                                                          "The recorder's arrays, for a run");

  py::class_<ClosedLoop>(mod, "ClosedLoop", "A law's closed loop on a fleet and graphs (loop.hpp)")
      .def(py::init<std::shared_ptr<FleetModel>, std::shared_ptr<Law>>(), py::arg("fleet"),
           py::arg("law"))
      .def_readonly("size", &ClosedLoop::size)
      .def_readonly("k", &ClosedLoop::k)
      .def_property_readonly("threads", &ClosedLoop::threads)
      .def(
          "set_threads",
          [](ClosedLoop& c, int slots) {
            py::gil_scoped_release release;
            c.set_threads(slots);
          },
          py::arg("threads"))
      .def("set_delays", &ClosedLoop::set_delays, py::arg("values"), py::arg("robots"),
           py::arg("max_delay"))
      .def(
          "add_graph",
          [](ClosedLoop& c, std::vector<long> indptr, std::vector<long> indices,
             std::vector<double> values) {
            c.coupling.add_graph(std::move(indptr), std::move(indices), std::move(values));
          },
          py::arg("indptr"), py::arg("indices"), py::arg("values"))
      .def(
          "set_external",
          [](ClosedLoop& c, py::object f) {
            if (f.is_none()) {
              c.external = nullptr;
              return;
            }
            const long n = c.n, m = c.m;
            c.external = [f, n, m](double t, const double* q, const double* v, double* out) {
              py::gil_scoped_acquire acquire;
              py::array_t<double> qa({n, m}, q);  // copies: the callable may keep them
              py::array_t<double> va({n, m}, v);
              py::array_t<double> oa({n, m}, out, py::none());
              f(t, qa, va, oa);
            };
          },
          py::arg("external"), "f(t, q (n, m), v (n, m), out (n, m)) filling out, or None")
      .def(
          "set_initial_history",
          [](ClosedLoop& c, py::object phi) {
            if (phi.is_none()) {
              c.history.before_zero = nullptr;
              return;
            }
            const long width = c.n * c.k;
            c.history.before_zero = [phi, width](double t, double* out) {
              py::gil_scoped_acquire acquire;
              In got = phi(t).cast<In>();
              const double* p = in_ptr(got, width, "initial_history");
              std::copy(p, p + width, out);
            };
          },
          py::arg("phi"), "phi(t) -> (n k,) the signal before t = 0, or None")
      .def(
          "history_start",
          [](ClosedLoop& c, const In& y0) {
            c.history.start(in_ptr(y0, c.n * c.k, "y0"));
            c.restart();
          },
          py::arg("y0"))
      .def_property_readonly("history_count",
                             [](const ClosedLoop& c) { return static_cast<long>(c.history.count()); })
      .def_property_readonly("history_bytes", [](const ClosedLoop& c) { return c.history.bytes(); })
      .def_property_readonly("delayed", [](const ClosedLoop& c) { return c.coupling.delayed(); })
      .def(
          "derivative",
          [](ClosedLoop& c, const In& x, double t, int graph, py::array dx) {
            const double* px = in_ptr(x, c.size, "x");
            double* pd = out_ptr(dx, c.size, "dx");
            py::gil_scoped_release release;
            c.derivative(px, t, graph, pd);
          },
          py::arg("x"), py::arg("t"), py::arg("graph"), py::arg("dx"))
      .def(
          "last_stage",
          [](const ClosedLoop& c, py::array tau, py::array y) {
            std::copy(c.tau().begin(), c.tau().end(), out_ptr(tau, c.nm, "tau"));
            std::copy(c.y().begin(), c.y().end(), out_ptr(y, c.n * c.k, "y"));
          },
          py::arg("tau"), py::arg("y"), "the last stage's tau (n, m) and y (n, k) into the arrays")
      .def(
          "outputs",
          [](ClosedLoop& c, std::vector<py::array> out) {
            const auto& widths = c.law()->output_widths;
            if (out.size() != widths.size())
              throw std::invalid_argument("outputs: expected " + std::to_string(widths.size()) +
                                          " arrays");
            std::vector<double*> rows;
            for (size_t o = 0; o < out.size(); ++o)
              rows.push_back(out_ptr(out[o], c.n * widths[o], "an output"));
            py::gil_scoped_release release;
            c.outputs(rows.data());
          },
          py::arg("out"))
      .def(
          "rk4",
          [](ClosedLoop& c, const In& x, const In& k1, double t, double h, int graph,
             py::array out) {
            const double *px = in_ptr(x, c.size, "x"), *pk = in_ptr(k1, c.size, "k1");
            double* po = out_ptr(out, c.size, "out");
            c.coupling.check_graph(graph);
            py::gil_scoped_release release;
            c.step(px, pk, t, h, graph, po);
          },
          py::arg("x"), py::arg("k1"), py::arg("t"), py::arg("h"), py::arg("graph"),
          py::arg("out"))
      .def(
          "push_history",
          [](ClosedLoop& c, double t, const In& dx, std::optional<In> left) {
            c.push_history(t, in_ptr(dx, c.size, "dx"),
                           left ? in_ptr(*left, c.size, "dx_left") : nullptr);
          },
          py::arg("t"), py::arg("dx"), py::arg("dx_left") = py::none())
      .def(
          "record",
          [](const ClosedLoop& c, py::array t, py::array q, py::array v, py::array tau,
             py::array y, py::array x, py::array g, std::vector<py::array> outputs, long k) {
            return make_record(c, t, q, v, tau, y, x, g, std::move(outputs), k);
          },
          py::arg("t"), py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("y"), py::arg("x"),
          py::arg("g"), py::arg("outputs"), py::arg("k"),
          "the recorder's arrays as a Record for run (written from sample k on)")
      .def(
          "run",
          [](ClosedLoop& c, py::array x, const In& a, const In& b, const InInt& g,
             const InInt& flags, std::shared_ptr<RecordArrays> record) {
            const py::ssize_t count = a.size();
            double* px = out_ptr(x, c.size, "x");
            const double *pa = in_ptr(a, count, "a"), *pb = in_ptr(b, count, "b");
            if (g.size() != count || flags.size() != count)
              throw std::invalid_argument("run: a, b, g and flags must have one entry per interval");
            const long long *pg = g.data(), *pf = flags.data();
            c.interrupted = [] {
              py::gil_scoped_acquire acquire;
              return PyErr_CheckSignals() != 0;
            };
            long done;
            {
              py::gil_scoped_release release;
              done = c.run(px, pa, pb, pg, pf, static_cast<long>(count),
                           record ? &record->rec : nullptr);
            }
            c.interrupted = nullptr;
            if (done < 0) throw py::error_already_set();  // the signal handler's exception
            return py::make_tuple(done, record ? record->rec.k : 0);
          },
          py::arg("x"), py::arg("a"), py::arg("b"), py::arg("g"), py::arg("flags"),
          py::arg("record") = nullptr,
          "run the schedule's intervals in place on x: (intervals done, the recorder's next "
          "sample)");
}
