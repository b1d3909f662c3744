// Python bindings of the fleet: RobotSpec and FleetModel's batched physics (one call for
// every robot, the GIL released, robots across the fleet's thread pool).
#pragma once

#include "bind_util.hpp"

namespace lagcons {

inline void bind_fleet(py::module_& mod) {
  using namespace bind;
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

}

}  // namespace lagcons
