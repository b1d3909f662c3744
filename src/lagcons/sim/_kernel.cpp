// The paper's closed loop (NetworkDynamics in simulator.py) as whole RK4 steps in C++.
//
// One translation unit on purpose: Pinocchio's headers cost most of the compile time.
// The arithmetic follows the numpy kernel operation by operation (same products, same
// order where numpy's is known), so the two agree to rounding; the tests hold them equal
// to 1e-12 relative. Delays and external torques are not here yet: simulate runs those
// on numpy.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <map>
#ifdef _OPENMP
#include <omp.h>
#endif
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/energy.hpp"
#include "pinocchio/algorithm/regressor.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/serialization.hpp"

namespace py = pybind11;
using Vec = Eigen::VectorXd;
// aba and the kinetic energy are instantiated in libpinocchio_default for Ref arguments:
// calling them with Refs uses the library's code (the one the Python bindings run)
// instead of a second, slower instantiation here
using CRef = Eigen::Ref<const Vec>;
// the regressor is instantiated there for VectorXd arguments; GCC still inlines its own
// copy of it unless called through a pointer to the library's instantiation
using RegressorFn = pinocchio::Data::MatrixXs& (*)(const pinocchio::Model&, pinocchio::Data&,
                                                   const Eigen::MatrixBase<Vec>&,
                                                   const Eigen::MatrixBase<Vec>&,
                                                   const Eigen::MatrixBase<Vec>&);
RegressorFn const volatile regressor =
    &pinocchio::computeJointTorqueRegressor<double, 0, pinocchio::JointCollectionDefaultTpl, Vec,
                                            Vec, Vec>;
using IntVec = std::vector<long>;
using Arr = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IArr = py::array_t<long, py::array::c_style | py::array::forcecast>;

namespace {

IntVec ints(const IArr& a) {
  auto r = a.unchecked<1>();
  IntVec out(static_cast<size_t>(r.shape(0)));
  for (py::ssize_t k = 0; k < r.shape(0); ++k) out[static_cast<size_t>(k)] = r(k);
  return out;
}

std::vector<double> doubles(const Arr& a) {
  auto info = a.request();
  const double* p = static_cast<const double*>(info.ptr);
  return std::vector<double>(p, p + info.size);
}

double* mut_ptr(Arr& a, py::ssize_t size, const char* name) {
  auto info = a.request(true);
  if (info.size != size)
    throw std::invalid_argument(std::string(name) + ": expected " + std::to_string(size) +
                                " entries, got " + std::to_string(info.size));
  return static_cast<double*>(info.ptr);
}

struct Robot {
  long mid = 0;  // its model in Kernel::models (robots of one URDF share it)
  long p = 0, p_full = 0, n_body = 0, theta_offset = 0, nq = 0;
  IntVec columns;
  IntVec damping_rows, damping_flat, coulomb_rows, coulomb_flat, armature_rows, armature_flat;
  double term_inv_vf = 1.0;
  IntVec plain_q, plain_v, cos_q, sin_q, cont_v;
  bool continuous = false;
  std::vector<double> D, Fc, inv_vf, armature_energy;
  // work
  std::vector<double> Y;  // (m, p_full) row-major
  std::vector<double> theta_full, ys;
  Vec q_pin, hs, hd, zd, vv, tau_in, zeros;
};

struct Graph {
  // z' rows = CSR over the stacked [-alpha v; xi] (2n rows of m)
  IntVec indptr, indices;
  std::vector<double> values;
};

class Kernel {
 public:
  long n, m, nm, size;
  double alpha;
  int k_mode, g_mode;  // 0 scalar, 1 diagonal, 2 full
  double k_scalar = 0, g_scalar = 0;
  std::vector<double> neg_k;  // (n, m) or (n, m, m)
  std::vector<double> neg_g;  // (n_theta) or per robot (p_i, p_i) blocks
  bool friction;
  std::vector<Robot> robots;
  // the distinct models (and gravity-free copies), and their Data: one per model and
  // thread, so that robots of one model evaluated in turn reuse a Data hot in cache
  std::map<std::string, long> model_ids;
  std::vector<pinocchio::Model> models, models0;
  std::vector<std::vector<pinocchio::Data>> datas, datas0;
  std::vector<Graph> graphs;
  // stage buffers
  std::vector<double> X, s, nav_xi, zd, tau, eff, tmp, energy;
  std::vector<double> k1, k2, k3, k4;
  std::vector<long> gamma_block;  // offset of robot i's (p_i, p_i) Gamma block
  int threads = 1;  // robots split across threads (OpenMP), each robot its own Data

  Kernel(long n_, long m_, double alpha_, int k_mode_, double k_scalar_, const Arr& neg_k_,
         int g_mode_, double g_scalar_, const Arr& neg_g_, bool friction_)
      : n(n_), m(m_), nm(n_ * m_), size(0), alpha(alpha_), k_mode(k_mode_), g_mode(g_mode_),
        k_scalar(k_scalar_), g_scalar(g_scalar_), friction(friction_) {
    neg_k = doubles(neg_k_);
    neg_g = doubles(neg_g_);
  }

  void add_robot(const std::string& model_text, long p, long theta_offset, const IArr& columns,
                 long n_body, long p_full, const IArr& damping_rows, const IArr& damping_flat,
                 const IArr& coulomb_rows, const IArr& coulomb_flat, const IArr& armature_rows,
                 const IArr& armature_flat, double term_vf, const IArr& plain_q,
                 const IArr& plain_v, const IArr& cos_q, const IArr& sin_q, const IArr& cont_v,
                 const Arr& D, const Arr& Fc, const Arr& inv_vf, const Arr& armature_energy) {
    auto found = model_ids.find(model_text);
    long mid;
    if (found == model_ids.end()) {
      pinocchio::Model model;
      model.loadFromString(model_text);
      if (model.nv != m)
        throw std::invalid_argument("robot " + std::to_string(robots.size()) + " has nv = " +
                                    std::to_string(model.nv) + ", the fleet m = " +
                                    std::to_string(m));
      pinocchio::Model model0 = model;
      model0.gravity.linear().setZero();
      mid = static_cast<long>(models.size());
      model_ids[model_text] = mid;
      models.push_back(model);
      models0.push_back(model0);
      datas.emplace_back(1, pinocchio::Data(model));
      datas0.emplace_back(1, pinocchio::Data(model0));
    } else {
      mid = found->second;
    }
    robots.emplace_back();
    Robot& r = robots.back();
    r.mid = mid;
    r.p = p;
    r.theta_offset = theta_offset;
    r.columns = ints(columns);
    r.n_body = n_body;
    r.p_full = p_full;
    r.damping_rows = ints(damping_rows);
    r.damping_flat = ints(damping_flat);
    r.coulomb_rows = ints(coulomb_rows);
    r.coulomb_flat = ints(coulomb_flat);
    r.armature_rows = ints(armature_rows);
    r.armature_flat = ints(armature_flat);
    r.term_inv_vf = 1.0 / term_vf;
    r.plain_q = ints(plain_q);
    r.plain_v = ints(plain_v);
    r.cos_q = ints(cos_q);
    r.sin_q = ints(sin_q);
    r.cont_v = ints(cont_v);
    r.continuous = !r.cos_q.empty();
    r.nq = models[static_cast<size_t>(mid)].nq;
    r.D = doubles(D);
    r.Fc = doubles(Fc);
    r.inv_vf = doubles(inv_vf);
    r.armature_energy = doubles(armature_energy);
    r.Y.assign(static_cast<size_t>(m * p_full), 0.0);
    r.theta_full.assign(static_cast<size_t>(p_full), 0.0);
    r.ys.assign(static_cast<size_t>(p_full), 0.0);
    r.q_pin = Vec::Zero(r.nq);
    r.hs = Vec::Zero(m);
    r.hd = Vec::Zero(m);
    r.zd = Vec::Zero(m);
    r.vv = Vec::Zero(m);
    r.tau_in = Vec::Zero(m);
    r.zeros = Vec::Zero(m);
  }

  void set_threads(int k) {
    if (k < 1) throw std::invalid_argument("threads must be >= 1, got " + std::to_string(k));
    threads = k;
    for (size_t j = 0; j < models.size(); ++j) {
      datas[j].resize(static_cast<size_t>(k), pinocchio::Data(models[j]));
      datas0[j].resize(static_cast<size_t>(k), pinocchio::Data(models0[j]));
    }
  }
  int get_threads() const { return threads; }

  static int thread_id() {
#ifdef _OPENMP
    return omp_get_thread_num();
#else
    return 0;
#endif
  }

  void finish(long size_) {
    size = size_;
    gamma_block.assign(static_cast<size_t>(n), 0);
    for (long i = 1; i < n; ++i)
      gamma_block[i] = gamma_block[i - 1] + robots[i - 1].p * robots[i - 1].p;
    for (auto* b : {&X, &k1, &k2, &k3, &k4}) b->assign(static_cast<size_t>(size), 0.0);
    for (auto* b : {&s, &zd, &tau, &eff, &tmp}) b->assign(static_cast<size_t>(nm), 0.0);
    nav_xi.assign(static_cast<size_t>(2 * nm), 0.0);
    energy.assign(static_cast<size_t>(n), 0.0);
  }

  void add_graph(const IArr& indptr, const IArr& indices, const Arr& values) {
    Graph g{ints(indptr), ints(indices), doubles(values)};
    if (static_cast<long>(g.indptr.size()) != n + 1)
      throw std::invalid_argument("graph: indptr must have n + 1 entries");
    graphs.push_back(std::move(g));
  }

  // x' at the state held in X; writes dx (size entries)
  void evaluate(int graph, double* dx) {
    const double* q = X.data();
    const double* v = X.data() + nm;
    const double* z = X.data() + 2 * nm;
    const double* theta = X.data() + 3 * nm;
    double* nav = nav_xi.data();
    double* xi = nav_xi.data() + nm;
    const double a = alpha;
    for (long k = 0; k < nm; ++k) {
      s[k] = v[k] - z[k];
      nav[k] = -a * v[k];
      xi[k] = a * q[k] + v[k];
    }
    // z' = [I, -L] [-alpha v; xi]
    const Graph& g = graphs[static_cast<size_t>(graph)];
    for (long i = 0; i < n; ++i) {
      double* out = zd.data() + i * m;
      for (long c = 0; c < m; ++c) out[c] = 0.0;
      for (long e = g.indptr[i]; e < g.indptr[i + 1]; ++e) {
        const double w = g.values[e];
        const double* src = nav_xi.data() + g.indices[e] * m;
        for (long c = 0; c < m; ++c) out[c] += w * src[c];
      }
    }
    // tau = -K s
    for (long i = 0; i < n; ++i) {
      const double* si = s.data() + i * m;
      double* ti = tau.data() + i * m;
      if (k_mode == 0) {
        for (long c = 0; c < m; ++c) ti[c] = si[c] * (-k_scalar);
      } else if (k_mode == 1) {
        for (long c = 0; c < m; ++c) ti[c] = si[c] * neg_k[i * m + c];
      } else {
        const double* Ki = neg_k.data() + i * m * m;
        for (long r_ = 0; r_ < m; ++r_) {
          double acc = 0.0;
          for (long c = 0; c < m; ++c) acc += Ki[r_ * m + c] * si[c];
          ti[r_] = acc;
        }
      }
    }
    double* dtheta = dx + 3 * nm;
    // robots are independent here (each its own Data, its own rows of tau, dv, dtheta):
    // any split across threads computes the same numbers
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (long i = 0; i < n; ++i) {
      Robot& r = robots[static_cast<size_t>(i)];
      const int tid = thread_id();
      const pinocchio::Model& model = models[static_cast<size_t>(r.mid)];
      const pinocchio::Model& model0 = models0[static_cast<size_t>(r.mid)];
      pinocchio::Data& data = datas[static_cast<size_t>(r.mid)][static_cast<size_t>(tid)];
      pinocchio::Data& data0 = datas0[static_cast<size_t>(r.mid)][static_cast<size_t>(tid)];
      const double* qi = q + i * m;
      const double* vi = v + i * m;
      const double* zi = z + i * m;
      const double* si = s.data() + i * m;
      double* ti = tau.data() + i * m;
      if (r.continuous) {
        for (size_t k = 0; k < r.plain_q.size(); ++k) r.q_pin[r.plain_q[k]] = qi[r.plain_v[k]];
        for (size_t k = 0; k < r.cos_q.size(); ++k) {
          r.q_pin[r.cos_q[k]] = std::cos(qi[r.cont_v[k]]);
          r.q_pin[r.sin_q[k]] = std::sin(qi[r.cont_v[k]]);
        }
      } else {
        for (long c = 0; c < m; ++c) r.q_pin[c] = qi[c];
      }
      for (long c = 0; c < m; ++c) {
        r.hs[c] = 0.5 * vi[c] + 0.5 * zi[c];
        r.hd[c] = 0.5 * vi[c] - 0.5 * zi[c];
        r.zd[c] = zd[i * m + c];
      }
      // Y_body = R(q, (v + z)/2, z') - R_0(q, (v - z)/2, 0); then the joint terms
      regressor(model, data, r.q_pin, r.hs, r.zd);
      regressor(model0, data0, r.q_pin, r.hd, r.zeros);
      const auto& Rg = data.jointTorqueRegressor;
      const auto& R0 = data0.jointTorqueRegressor;
      const long pf = r.p_full;
      for (long row = 0; row < m; ++row)
        for (long c = 0; c < r.n_body; ++c) r.Y[row * pf + c] = Rg(row, c) - R0(row, c);
      for (size_t k = 0; k < r.damping_flat.size(); ++k)
        r.Y[r.damping_flat[k]] = vi[r.damping_rows[k]];
      for (size_t k = 0; k < r.coulomb_flat.size(); ++k)
        r.Y[r.coulomb_flat[k]] = std::tanh(vi[r.coulomb_rows[k]] * r.term_inv_vf);
      for (size_t k = 0; k < r.armature_flat.size(); ++k)
        r.Y[r.armature_flat[k]] = zd[i * m + r.armature_rows[k]];
      // tau += Y_full theta_full; Ys = s^T Y_full
      for (long k = 0; k < r.p; ++k) r.theta_full[r.columns[k]] = theta[r.theta_offset + k];
      for (long row = 0; row < m; ++row) {
        double acc = 0.0;
        const double* Yr = r.Y.data() + row * pf;
        for (long c = 0; c < pf; ++c) acc += Yr[c] * r.theta_full[c];
        ti[row] = ti[row] + acc;
      }
      for (long c = 0; c < pf; ++c) {
        double acc = 0.0;
        for (long row = 0; row < m; ++row) acc += si[row] * r.Y[row * pf + c];
        r.ys[c] = acc;
      }
      double* dth = dtheta + r.theta_offset;
      if (g_mode == 0) {
        for (long k = 0; k < r.p; ++k) dth[k] = r.ys[r.columns[k]] * (-g_scalar);
      } else if (g_mode == 1) {
        for (long k = 0; k < r.p; ++k)
          dth[k] = r.ys[r.columns[k]] * neg_g[r.theta_offset + k];
      } else {
        // the robot's (p, p) block, stored after those of the robots before it
        const double* G = neg_g.data() + gamma_block[static_cast<size_t>(i)];
        for (long row = 0; row < r.p; ++row) {
          double acc = 0.0;
          for (long c = 0; c < r.p; ++c) acc += G[row * r.p + c] * r.ys[r.columns[c]];
          dth[row] = acc;
        }
      }
      // the plant: a = aba(q, v, tau - friction)
      for (long c = 0; c < m; ++c) r.vv[c] = vi[c];
      if (friction) {
        for (long c = 0; c < m; ++c) {
          double e = std::tanh(vi[c] * r.inv_vf[c]) * r.Fc[c];
          e = e + vi[c] * r.D[c];
          r.tau_in[c] = ti[c] - e;
        }
      } else {
        for (long c = 0; c < m; ++c) r.tau_in[c] = ti[c];
      }
      pinocchio::aba(model, data, CRef(r.q_pin), CRef(r.vv), CRef(r.tau_in));
      double* dv = dx + nm + i * m;
      for (long c = 0; c < m; ++c) dv[c] = data.ddq[c];
    }
    for (long k = 0; k < nm; ++k) {
      dx[k] = v[k];
      dx[2 * nm + k] = zd[k];
    }
  }

  void compute_energy() {
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
    for (long i = 0; i < n; ++i) {
      Robot& r = robots[static_cast<size_t>(i)];
      Eigen::Map<const Vec> si(s.data() + i * m, m);
      const size_t mid = static_cast<size_t>(r.mid);
      double e = pinocchio::computeKineticEnergy(models[mid], datas[mid][thread_id()],
                                                 CRef(r.q_pin), CRef(si));
      double arm = 0.0;
      for (long c = 0; c < m; ++c) arm += r.armature_energy[c] * (s[i * m + c] * s[i * m + c]);
      energy[i] = e + 0.5 * arm;
    }
  }

  void load(const double* x) { std::copy(x, x + size, X.begin()); }

  // one RK4 step from (t, x) of length h; k1 = f(t, x) already in k1
  void step(const double* x, double h, int graph, double* out) {
    const double half = 0.5 * h;
    for (long k = 0; k < size; ++k) X[k] = k1[k] * half + x[k];
    evaluate(graph, k2.data());
    for (long k = 0; k < size; ++k) X[k] = k2[k] * half + x[k];
    evaluate(graph, k3.data());
    for (long k = 0; k < size; ++k) X[k] = k3[k] * h + x[k];
    evaluate(graph, k4.data());
    const double sixth = h / 6.0;
    for (long k = 0; k < size; ++k) {
      double acc = k2[k] + k3[k];
      acc = acc * 2.0;
      acc = acc + k1[k];
      acc = acc + k4[k];
      out[k] = acc * sixth + x[k];
    }
  }

  // --- Python-facing ------------------------------------------------------------------
  // x' into dx, with tau, s, xi and the s energy of that stage into the given arrays
  void derivative(Arr x, int graph, Arr dx, Arr tau_out, Arr s_out, Arr xi_out, Arr e_out) {
    check_graph(graph);
    load(mut_ptr(x, size, "x"));
    double* d = mut_ptr(dx, size, "dx");
    evaluate(graph, d);
    compute_energy();
    std::copy(tau.begin(), tau.end(), mut_ptr(tau_out, nm, "tau"));
    std::copy(s.begin(), s.end(), mut_ptr(s_out, nm, "s"));
    std::copy(nav_xi.begin() + nm, nav_xi.end(), mut_ptr(xi_out, nm, "xi"));
    std::copy(energy.begin(), energy.end(), mut_ptr(e_out, n, "energy"));
  }

  // one RK4 step of length h from x (k1 = f(t, x) given) into out
  void rk4(Arr x, double h, int graph, Arr k1_in, Arr out) {
    check_graph(graph);
    const double* xp = mut_ptr(x, size, "x");
    const double* kp = mut_ptr(k1_in, size, "k1");
    std::copy(kp, kp + size, k1.begin());
    gil_free_step(xp, h, graph, mut_ptr(out, size, "out"));
  }

  // steps first..last-1 of length dt (the last cut at t_final), in place on x; returns
  // the steps done: it stops after the step where the state left (-1e10, 1e10) (or is NaN)
  long run(Arr x, long first, long last, double dt, double t_final, int graph) {
    check_graph(graph);
    double* xp = mut_ptr(x, size, "x");
    std::vector<double> next(static_cast<size_t>(size));
    py::gil_scoped_release release;
    for (long st = first; st < last; ++st) {
      const double t = static_cast<double>(st) * dt;
      const double t_end = std::min(static_cast<double>(st + 1) * dt, t_final);
      load(xp);
      evaluate(graph, k1.data());
      step(xp, t_end - t, graph, next.data());
      std::copy(next.begin(), next.end(), xp);
      for (long k = 0; k < size; ++k)
        if (!(xp[k] > -1e10 && xp[k] < 1e10)) return st - first + 1;
    }
    return last - first;
  }

  // the C++-only floor [s per RK4 step]: 4 stages x n robots x (2 regressor calls + aba)
  // on the last evaluated stage's inputs, best of `repeats` timings of `loops` steps
  double pinocchio_floor(long loops, long repeats) {
    py::gil_scoped_release release;
    double best = 1e300;
    for (long rep = 0; rep < repeats; ++rep) {
      auto t0 = std::chrono::steady_clock::now();
      for (long l = 0; l < loops; ++l)
        for (int stage = 0; stage < 4; ++stage)
          for (auto& r : robots) {
            const size_t j = static_cast<size_t>(r.mid);
            regressor(models[j], datas[j][0], r.q_pin, r.hs, r.zd);
            regressor(models0[j], datas0[j][0], r.q_pin, r.hd,
                                                   r.zeros);
            pinocchio::aba(models[j], datas[j][0], CRef(r.q_pin), CRef(r.vv), CRef(r.tau_in));
          }
      std::chrono::duration<double> d = std::chrono::steady_clock::now() - t0;
      best = std::min(best, d.count() / static_cast<double>(loops));
    }
    return best;
  }

  // like run, recording the state at the start of every step st with st % every == 0
  // into sample k, k + 1, ... of the recorder's arrays (t, q, v, tau, y, controller state,
  // graph, s, s energy); returns (steps done, samples written)
  std::pair<long, long> run_recording(Arr x, long first, long last, double dt, double t_final,
                                      int graph, long every, long k, Arr rt, Arr rq, Arr rv,
                                      Arr rtau, Arr ry, Arr rx, py::array_t<long long> rg,
                                      Arr rs, Arr re) {
    check_graph(graph);
    double* xp = mut_ptr(x, size, "x");
    auto cap = rt.request(true).size;
    auto at = [&](Arr& a, long width, const char* name) {
      return mut_ptr(a, cap * width, name);
    };
    double *pt = at(rt, 1, "t"), *pq = at(rq, nm, "q"), *pv = at(rv, nm, "v");
    double *ptau = at(rtau, nm, "tau"), *py_ = at(ry, nm, "y"), *px = at(rx, size - 2 * nm, "x");
    double *ps = at(rs, nm, "s"), *pe = at(re, n, "s_energy");
    auto ginfo = rg.request(true);
    if (ginfo.size != cap) throw std::invalid_argument("graph record: wrong size");
    long long* pg = static_cast<long long*>(ginfo.ptr);
    std::vector<double> next(static_cast<size_t>(size));
    py::gil_scoped_release release;
    long written = 0;
    for (long st = first; st < last; ++st) {
      const double t = static_cast<double>(st) * dt;
      const double t_end = std::min(static_cast<double>(st + 1) * dt, t_final);
      load(xp);
      evaluate(graph, k1.data());
      if (st % every == 0) {
        if (k + written >= cap) throw std::runtime_error("recorder full");
        const long kk = k + written;
        compute_energy();
        pt[kk] = t;
        std::copy(xp, xp + nm, pq + kk * nm);
        std::copy(xp + nm, xp + 2 * nm, pv + kk * nm);
        std::copy(tau.begin(), tau.end(), ptau + kk * nm);
        std::copy(nav_xi.begin() + nm, nav_xi.end(), py_ + kk * nm);
        std::copy(xp + 2 * nm, xp + size, px + kk * (size - 2 * nm));
        pg[kk] = graph;
        std::copy(s.begin(), s.end(), ps + kk * nm);
        std::copy(energy.begin(), energy.end(), pe + kk * n);
        ++written;
      }
      step(xp, t_end - t, graph, next.data());
      std::copy(next.begin(), next.end(), xp);
      for (long j = 0; j < size; ++j)
        if (!(xp[j] > -1e10 && xp[j] < 1e10)) return {st - first + 1, written};
    }
    return {last - first, written};
  }

 private:
  void gil_free_step(const double* x, double h, int graph, double* out) {
    py::gil_scoped_release release;
    step(x, h, graph, out);
  }
  void check_graph(int graph) const {
    if (graph < 0 || graph >= static_cast<int>(graphs.size()))
      throw std::invalid_argument("graph index " + std::to_string(graph) + " not in [0, " +
                                  std::to_string(graphs.size()) + ")");
  }
};

}  // namespace

PYBIND11_MODULE(_kernel, mod) {
  mod.doc() = "lagcons's compiled fleet kernel (the paper's controller, whole RK4 steps)";
  mod.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  py::class_<Kernel>(mod, "Kernel")
      .def(py::init<long, long, double, int, double, const Arr&, int, double, const Arr&, bool>())
      .def("add_robot", &Kernel::add_robot)
      .def("add_graph", &Kernel::add_graph)
      .def("finish", &Kernel::finish)
      .def("derivative", &Kernel::derivative)
      .def("rk4", &Kernel::rk4)
      .def("run", &Kernel::run)
      .def("run_recording", &Kernel::run_recording)
      .def("pinocchio_floor", &Kernel::pinocchio_floor)
      .def_property("threads", &Kernel::get_threads, &Kernel::set_threads);
}
