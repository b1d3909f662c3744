// The paper's closed loop (NetworkDynamics in simulator.py) as whole RK4 steps in C++.
//
// One translation unit on purpose: Pinocchio's headers cost most of the compile time.
// The arithmetic follows the numpy kernel operation by operation (same products, same
// order where numpy's is known), so the two agree to rounding; the tests hold them equal
// to 1e-12 relative. Delays: the kernel keeps the Hermite history of xi (as
// lagcons.sim.history.XiHistory does) and serves xi_j(t - T_ij) from it. External torques
// and a user's initial history are Python callables, called (with the GIL) once per stage.
// Threads: a pool whose workers claim robots one at a time (Pool below).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <thread>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define LAGCONS_PAUSE() _mm_pause()
#else
#define LAGCONS_PAUSE() ((void)0)
#endif

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/energy.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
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

// Worker threads that claim work items (robots) one at a time from an atomic ticket
// (epoch << 32 | next item). The calling thread claims items too and then waits only for
// the items already claimed: a worker the OS has not scheduled (another process holds the
// core) costs nothing, the caller does the stage alone. Which thread runs an item never
// changes what it computes (each item writes only its own outputs, each thread has its
// own Pinocchio Data), so any thread count gives bit-identical results.
class Pool {
 public:
  using Fn = void (*)(void* ctx, long item, int tid);

  explicit Pool(int workers) {
    for (int k = 0; k < workers; ++k) threads_.emplace_back([this, k] { work(k + 1); });
  }
  Pool(const Pool&) = delete;
  Pool& operator=(const Pool&) = delete;
  ~Pool() {
    stop_.store(true);
    {
      std::lock_guard<std::mutex> lock(mu_);
      cv_.notify_all();
    }
    for (auto& t : threads_) t.join();
  }

  // fn(ctx, item, tid) for item in [0, items), tid in [0, workers]; returns when all ran;
  // rethrows the first exception an item raised
  void run(long items, Fn fn, void* ctx) {
    const uint32_t e = epoch_.load(std::memory_order_relaxed) + 1;
    fn_.store(fn, std::memory_order_relaxed);
    ctx_.store(ctx, std::memory_order_relaxed);
    items_.store(items, std::memory_order_relaxed);
    done_.store(0, std::memory_order_relaxed);
    ticket_.store(static_cast<uint64_t>(e) << 32, std::memory_order_release);
    epoch_.store(e);  // seq_cst, paired with the sleepers' count (no lost wake-up)
    if (sleepers_.load() > 0) {
      std::lock_guard<std::mutex> lock(mu_);
      cv_.notify_all();
    }
    claim(e, 0);
    for (long spins = 0; done_.load(std::memory_order_acquire) < items; ++spins) {
      if (spins < 4096)
        LAGCONS_PAUSE();
      else
        std::this_thread::yield();  // a worker holding an item is not running
    }
    if (error_) {
      std::exception_ptr err = error_;
      error_ = nullptr;
      std::rethrow_exception(err);
    }
  }

 private:
  void claim(uint32_t e, int tid) {
    uint64_t t = ticket_.load(std::memory_order_acquire);
    for (;;) {
      if (static_cast<uint32_t>(t >> 32) != e) return;
      const long item = static_cast<long>(t & 0xffffffffu);
      if (item >= items_.load(std::memory_order_relaxed)) return;
      if (!ticket_.compare_exchange_weak(t, t + 1, std::memory_order_acq_rel,
                                         std::memory_order_acquire))
        continue;
      // epoch e cannot finish before this item is done: fn and ctx are still e's
      try {
        fn_.load(std::memory_order_relaxed)(ctx_.load(std::memory_order_relaxed), item, tid);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!error_) error_ = std::current_exception();
      }
      done_.fetch_add(1, std::memory_order_release);
      t = ticket_.load(std::memory_order_acquire);
    }
  }

  void work(int tid) {
    uint32_t seen = 0;
    while (!stop_.load()) {
      uint32_t e = epoch_.load();
      if (e != seen) {
        seen = e;
        claim(e, tid);
        continue;
      }
      // spin a little (stages follow each other within microseconds), then sleep
      auto t0 = std::chrono::steady_clock::now();
      bool changed = false;
      for (long spins = 0; !changed; ++spins) {
        LAGCONS_PAUSE();
        changed = epoch_.load(std::memory_order_relaxed) != seen || stop_.load();
        if ((spins & 63) == 63 &&
            std::chrono::steady_clock::now() - t0 > std::chrono::microseconds(200))
          break;
      }
      if (changed) continue;
      std::unique_lock<std::mutex> lock(mu_);
      sleepers_.fetch_add(1);
      cv_.wait(lock, [&] { return stop_.load() || epoch_.load() != seen; });
      sleepers_.fetch_sub(1);
    }
  }

  std::vector<std::thread> threads_;
  std::atomic<uint64_t> ticket_{0};
  std::atomic<long> done_{0};
  std::atomic<long> items_{0};
  std::atomic<Fn> fn_{nullptr};
  std::atomic<void*> ctx_{nullptr};
  std::atomic<uint32_t> epoch_{0};
  std::atomic<bool> stop_{false};
  std::atomic<int> sleepers_{0};
  std::mutex mu_;
  std::condition_variable cv_;
  std::exception_ptr error_;
};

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
  IntVec damping_row, damping_col, coulomb_row, coulomb_col, armature_row, armature_col;
  // work
  std::vector<double> theta_full, ys, tau_y;
  Vec q_pin, hs, hd, zd, vv, tau_in, zeros;
};

struct Graph {
  // z' rows = CSR over the source rows (m each): [-alpha v (n); xi (n); delayed sources]
  IntVec indptr, indices;
  std::vector<double> values;
  IntVec delayed;  // the delayed sources (0-based among them) this graph reads
};

// The Hermite history of xi, as lagcons.sim.history.XiHistory keeps it: at every step
// boundary t_k the rows [xi'(t_k-), xi(t_k), xi'(t_k+)]; older samples than the largest
// delay (plus one interval) are dropped.
struct History {
  long nm = 0;
  double max_delay = 0.0;
  std::vector<double> times;  // sample k is times[k - base] ... kept from index base
  std::vector<double> rows;   // 3 nm per sample
  size_t base = 0;            // first live sample
  std::vector<double> xi0;    // xi(0): the history before t = 0 without a callable

  size_t count() const { return times.size() - base; }
  // append the sample at t; returns its rows (d_left, xi, d_right)
  double* push(double t) {
    // drop what no query can reach: keep the last sample at or before t - max_delay
    const double horizon = t - max_delay;
    while (count() >= 2 && times[base + 1] <= horizon) ++base;
    if (base > 64 && base * 2 > times.size()) {
      times.erase(times.begin(), times.begin() + static_cast<long>(base));
      rows.erase(rows.begin(), rows.begin() + static_cast<long>(base * 3 * nm));
      base = 0;
    }
    times.push_back(t);
    rows.resize(rows.size() + static_cast<size_t>(3 * nm));
    return rows.data() + (times.size() - 1) * 3 * nm;
  }
};

using Motion = pinocchio::Motion;
using Force = pinocchio::Force;
using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;

// A joint of a model: where its velocities sit, its parent, its motion subspace S in its
// own frame (constant, with a zero bias c, for every joint a URDF can give: revolute,
// continuous, prismatic, planar, floating; checked at a random state; recomputed per
// stage for the others)
struct JointInfo {
  long idx_v = 0, nv = 0;
  pinocchio::JointIndex parent = 0;
  bool constant_s = true;
  Mat6x S;
};

std::vector<JointInfo> describe_joints(const pinocchio::Model& model) {
  std::vector<JointInfo> out(static_cast<size_t>(model.njoints));
  pinocchio::Data data(model);
  const Vec q0 = pinocchio::neutral(model);
  for (pinocchio::JointIndex i = 1; i < static_cast<pinocchio::JointIndex>(model.njoints); ++i) {
    JointInfo& J = out[i];
    const auto& jm = model.joints[i];
    J.idx_v = jm.idx_v();
    J.nv = jm.nv();
    J.parent = model.parents[i];
    const std::string name = jm.shortname();
    const bool varying = name.find("SphericalZYX") != std::string::npos ||
                         name.find("Universal") != std::string::npos ||
                         name.find("Composite") != std::string::npos ||
                         name.find("Mimic") != std::string::npos;
    jm.calc(data.joints[i], q0);
    J.S = data.joints[i].S().matrix();
    // constant S, checked, and a zero bias c(q, v): then the joint's motion is S v
    Vec q1 = pinocchio::randomConfiguration(model, -Vec::Ones(model.nq), Vec::Ones(model.nq));
    Vec v1 = Vec::LinSpaced(model.nv, 0.3, 1.7);
    jm.calc(data.joints[i], q1, v1);
    const auto& jd = data.joints[i];
    const Eigen::Matrix<double, 6, 1> sv = J.S * v1.segment(J.idx_v, J.nv);
    J.constant_s = !varying && jd.c().toVector().isZero(0.0) &&
                   (jd.S().matrix() - J.S).isZero(0.0) &&
                   (jd.v().toVector() - sv).isZero(1e-14);
  }
  return out;
}

// S x, the motion of joint rates x (nv of them) through motion subspace S
inline Motion subspace_times(const Mat6x& S, const double* x, long nv) {
  if (nv == 1) return Motion(Eigen::Matrix<double, 6, 1>(S.col(0) * x[0]));
  return Motion(Eigen::Matrix<double, 6, 1>(S * Eigen::Map<const Vec>(x, nv)));
}

// Per (model, thread): the motions and body regressors of the Slotine-Li pass
struct Work {
  pinocchio::container::aligned_vector<Motion> vd, ad, w;
  std::vector<Mat6x> S;  // per stage, for joints whose S varies
  Eigen::Matrix<double, 6, 10> B, B0;
  explicit Work(const pinocchio::Model& model)
      : vd(static_cast<size_t>(model.njoints), Motion::Zero()),
        ad(static_cast<size_t>(model.njoints), Motion::Zero()),
        w(static_cast<size_t>(model.njoints), Motion::Zero()),
        S(static_cast<size_t>(model.njoints)) {}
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
  std::vector<std::vector<JointInfo>> joint_info;  // per model
  std::vector<std::vector<Work>> works;             // per model and thread
  std::vector<Graph> graphs;
  // stage buffers; nav_xi holds the source rows [-alpha v; xi; delayed sources]
  std::vector<double> X, s, nav_xi, zd, tau, eff, tmp, energy;
  std::vector<double> k1, k2, k3, k4;
  std::vector<long> gamma_block;  // offset of robot i's (p_i, p_i) Gamma block
  int threads = 1;                // robots split across threads (Pool), each its own Data
  std::unique_ptr<Pool> pool;
  double* stage_dx = nullptr;  // where the robots' stage writes (robot_stage)
  // delays: source p reads xi_{delay_source[p]}(t - delay_value[p])
  std::vector<double> delay_value;
  IntVec delay_source;
  bool delayed = false;
  History history;
  py::object initial_history = py::none();  // or phi(t) -> (n m,) for t < 0
  double initial_at = 0.0;     // the time of the cached phi row
  std::vector<double> initial_row;
  bool initial_cached = false;
  // external torque: None, or f(t, q (n, m), v (n, m), out (n, m)) filling out
  py::object external = py::none();
  bool external_on = false;
  std::vector<double> external_tau;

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
      joint_info.push_back(describe_joints(model));
      works.emplace_back(1, Work(model));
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
    // a joint term's entry (row, column) of the full regressor, from its flat index
    auto split = [&](const IntVec& flat, IntVec& row, IntVec& col) {
      for (long f : flat) {
        row.push_back(f / p_full);
        col.push_back(f % p_full);
      }
    };
    split(r.damping_flat, r.damping_row, r.damping_col);
    split(r.coulomb_flat, r.coulomb_row, r.coulomb_col);
    split(r.armature_flat, r.armature_row, r.armature_col);
    std::vector<long> term_cols(r.damping_col);
    term_cols.insert(term_cols.end(), r.coulomb_col.begin(), r.coulomb_col.end());
    term_cols.insert(term_cols.end(), r.armature_col.begin(), r.armature_col.end());
    std::sort(term_cols.begin(), term_cols.end());
    if (std::adjacent_find(term_cols.begin(), term_cols.end()) != term_cols.end() ||
        (!term_cols.empty() && (term_cols.front() < n_body || term_cols.back() >= p_full)))
      throw std::invalid_argument("add_robot: joint-term columns must be distinct, after the "
                                  "body columns");
    r.theta_full.assign(static_cast<size_t>(p_full), 0.0);
    r.ys.assign(static_cast<size_t>(p_full), 0.0);
    r.tau_y.assign(static_cast<size_t>(m), 0.0);
    r.q_pin = Vec::Zero(r.nq);
    r.hs = Vec::Zero(m);
    r.hd = Vec::Zero(m);
    r.zd = Vec::Zero(m);
    r.vv = Vec::Zero(m);
    r.tau_in = Vec::Zero(m);
    r.zeros = Vec::Zero(m);
  }

  ~Kernel() {
    py::gil_scoped_release release;  // the workers never take the GIL; joining is quick
    pool.reset();
  }

  void set_threads(int k) {
    if (k < 1) throw std::invalid_argument("threads must be >= 1, got " + std::to_string(k));
    {
      py::gil_scoped_release release;
      pool.reset();
    }
    threads = k;
    for (size_t j = 0; j < models.size(); ++j) {
      datas[j].resize(static_cast<size_t>(k), pinocchio::Data(models[j]));
      datas0[j].resize(static_cast<size_t>(k), pinocchio::Data(models0[j]));
      works[j].resize(static_cast<size_t>(k), Work(models[j]));
    }
    if (k > 1) pool = std::make_unique<Pool>(k - 1);
  }
  int get_threads() const { return threads; }

  // fn(this, i, tid) for every robot i, across the pool's threads when there is one
  void for_robots(Pool::Fn fn) {
    if (pool) {
      pool->run(n, fn, this);
    } else {
      for (long i = 0; i < n; ++i) fn(this, i, 0);
    }
  }

  // delays: P delayed sources (value [s], robot), the largest delay
  void set_delays(const Arr& values, const IArr& sources, double max_delay) {
    delay_value = doubles(values);
    delay_source = ints(sources);
    if (delay_value.size() != delay_source.size())
      throw std::invalid_argument("set_delays: values and sources differ in length");
    for (long j : delay_source)
      if (j < 0 || j >= n) throw std::invalid_argument("set_delays: source robot out of range");
    delayed = !delay_value.empty();
    history.nm = nm;
    history.max_delay = max_delay;
  }

  void set_initial_history(py::object phi) {
    initial_history = std::move(phi);
    initial_cached = false;
  }

  void set_external(py::object f) {
    external = std::move(f);
    external_on = !external.is_none();
    external_tau.assign(static_cast<size_t>(nm), 0.0);
  }

  // the history restarts from xi(0) = xi0 (also its value before t = 0 without phi)
  void history_start(const Arr& xi0) {
    history.xi0 = doubles(xi0);
    if (static_cast<long>(history.xi0.size()) != nm)
      throw std::invalid_argument("history_start: xi0 must have n m entries");
    history.times.clear();
    history.rows.clear();
    history.base = 0;
    initial_cached = false;
  }

  // the sample at step boundary t from the stage just evaluated there (xi in the source
  // rows, v in X, v' in dx); d_left from dx_left (the old graph's stage) or = d_right
  void push_sample(double t, const double* dx, const double* dx_left) {
    double* rows = history.push(t);
    const double* v = X.data() + nm;
    std::copy(nav_xi.begin() + nm, nav_xi.begin() + 2 * nm, rows + nm);
    for (long k = 0; k < nm; ++k) {
      double d = v[k] * alpha;
      rows[2 * nm + k] = d + dx[nm + k];
    }
    if (dx_left == nullptr) {
      std::copy(rows + 2 * nm, rows + 3 * nm, rows);
    } else {
      for (long k = 0; k < nm; ++k) {
        double d = v[k] * alpha;
        rows[k] = d + dx_left[nm + k];
      }
    }
  }

  void finish(long size_) {
    size = size_;
    gamma_block.assign(static_cast<size_t>(n), 0);
    for (long i = 1; i < n; ++i)
      gamma_block[i] = gamma_block[i - 1] + robots[i - 1].p * robots[i - 1].p;
    for (auto* b : {&X, &k1, &k2, &k3, &k4}) b->assign(static_cast<size_t>(size), 0.0);
    for (auto* b : {&s, &zd, &tau, &eff, &tmp}) b->assign(static_cast<size_t>(nm), 0.0);
    nav_xi.assign(static_cast<size_t>(2 * nm) + delay_value.size() * static_cast<size_t>(m), 0.0);
    energy.assign(static_cast<size_t>(n), 0.0);
  }

  // z' of a graph: CSR rows over the sources (columns 0..n-1: -alpha v, n..2n-1: xi,
  // 2n + p: delayed source p, see set_delays)
  void add_graph(const IArr& indptr, const IArr& indices, const Arr& values) {
    Graph g{ints(indptr), ints(indices), doubles(values), {}};
    if (static_cast<long>(g.indptr.size()) != n + 1)
      throw std::invalid_argument("graph: indptr must have n + 1 entries");
    const long sources = 2 * n + static_cast<long>(delay_value.size());
    std::vector<bool> used(delay_value.size(), false);
    for (long c : g.indices) {
      if (c < 0 || c >= sources) throw std::invalid_argument("graph: column out of range");
      if (c >= 2 * n) used[static_cast<size_t>(c - 2 * n)] = true;
    }
    for (size_t p = 0; p < used.size(); ++p)
      if (used[p]) g.delayed.push_back(static_cast<long>(p));
    graphs.push_back(std::move(g));
  }

  // Where xi(when) comes from: a row of n m values (before the first sample: phi's or
  // xi(0); one sample: its xi), or the Hermite weights on the interval that holds `when`
  struct Located {
    const double* row = nullptr;  // xi of every robot, or null: Hermite from r0
    const double* r0 = nullptr;   // rows xi_k, d_right_k, d_left_{k+1}, xi_{k+1}, nm apart
    double w0 = 0, w1 = 0, w2 = 0, w3 = 0;
  };

  Located locate(double when) {
    const History& h = history;
    const size_t count = h.count();
    Located at;
    if (count == 0 || when < h.times[h.base]) {
      at.row = h.xi0.data();
      if (!initial_history.is_none()) {
        if (!initial_cached || initial_at != when) {
          py::gil_scoped_acquire acquire;
          Arr got = initial_history(when).cast<Arr>();
          if (got.size() != nm)
            throw std::runtime_error("initial_history: expected n m entries");
          initial_row.assign(got.data(), got.data() + nm);
          initial_at = when;
          initial_cached = true;
        }
        at.row = initial_row.data();
      }
      return at;
    }
    const double* rows = h.rows.data();
    if (count == 1) {
      at.row = rows + h.base * 3 * nm + nm;
      return at;
    }
    // k: the last sample at or before `when`, at most count - 2 (as bisect_right - 1)
    auto first = h.times.begin() + static_cast<long>(h.base);
    size_t k = static_cast<size_t>(std::upper_bound(first, h.times.end(), when) - first);
    k = k == 0 ? 0 : k - 1;
    if (k > count - 2) k = count - 2;
    const double t0 = *(first + static_cast<long>(k));
    const double hh = *(first + static_cast<long>(k) + 1) - t0;
    const double sx = (when - t0) / hh;
    const double s2 = sx * sx;
    const double s3 = s2 * sx;
    at.w0 = 2 * s3 - 3 * s2 + 1;
    at.w1 = (s3 - 2 * s2 + sx) * hh;
    at.w2 = (s3 - s2) * hh;
    at.w3 = -2 * s3 + 3 * s2;
    at.r0 = rows + (h.base + k) * 3 * nm + nm;
    return at;
  }

  // xi_j at the located time into out (m)
  void xi_at(const Located& at, long j, double* out) const {
    if (at.row != nullptr) {
      std::copy(at.row + j * m, at.row + (j + 1) * m, out);
      return;
    }
    const double* r0 = at.r0 + j * m;
    for (long c = 0; c < m; ++c) {
      double acc = at.w0 * r0[c];
      acc = acc + at.w1 * r0[nm + c];
      acc = acc + at.w2 * r0[2 * nm + c];
      acc = acc + at.w3 * r0[3 * nm + c];
      out[c] = acc;
    }
  }

  // x' at time t of the state held in X; writes dx (size entries)
  void evaluate(double t, int graph, double* dx) {
    const double* q = X.data();
    const double* v = X.data() + nm;
    const double* z = X.data() + 2 * nm;
    double* nav = nav_xi.data();
    double* xi = nav_xi.data() + nm;
    const double a = alpha;
    for (long k = 0; k < nm; ++k) {
      s[k] = v[k] - z[k];
      nav[k] = -a * v[k];
      xi[k] = a * q[k] + v[k];
    }
    const Graph& g = graphs[static_cast<size_t>(graph)];
    // the delayed sources this graph reads: xi_j(t - T), located once per delay value
    // (the sources are sorted by delay)
    Located at;
    double at_when = 0.0;
    bool located = false;
    for (long p : g.delayed) {
      const double when = t - delay_value[static_cast<size_t>(p)];
      if (!located || when != at_when) {
        at = locate(when);
        at_when = when;
        located = true;
      }
      xi_at(at, delay_source[static_cast<size_t>(p)], nav + (2 * n + p) * m);
    }
    // z' = [I, -L] [-alpha v; xi; delayed xi]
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
    if (external_on) {
      py::gil_scoped_acquire acquire;
      // views of the kernel's buffers: the callable reads q, v and fills out
      py::array_t<double> qa({n, m}, const_cast<double*>(q), py::none());
      py::array_t<double> va({n, m}, const_cast<double*>(v), py::none());
      py::array_t<double> oa({n, m}, external_tau.data(), py::none());
      external(t, qa, va, oa);
    }
    // robots are independent here (each its own Data, its own rows of tau, dv, dtheta):
    // any split across threads computes the same numbers
    stage_dx = dx;
    for_robots([](void* k, long i, int tid) { static_cast<Kernel*>(k)->robot_stage(i, tid); });
    for (long k = 0; k < nm; ++k) {
      dx[k] = v[k];
      dx[2 * nm + k] = zd[k];
    }
  }

  // The body part of Y theta_hat into r.tau_y and of Y^T s into r.ys[0, n_body), with
  // Y = R(q, hs, z') - R_0(q, hd, 0) (Pinocchio's joint torque regressor with and without
  // gravity, hs = (v + z)/2, hd = (v - z)/2), in O(n) without forming Y. One forward pass
  // gives each body j its velocity and gravity-biased acceleration for (hs, z'), those
  // for (hd, 0), and w_j, its velocity for joint rates s; with B_j = bodyRegressor(hs
  // motion) - bodyRegressor(hd motion), body j's columns of Y are S_i^T X*_{i<-j} B_j for
  // its ancestors i, so s^T Y_j = w_j^T B_j and Y theta = the torques of the body forces
  // f_j = B_j theta_j summed down the tree (one backward pass of 6-vectors).
  void slotine_li(const pinocchio::Model& model, pinocchio::Data& data, Work& wk,
                  const std::vector<JointInfo>& info, Robot& r, const double* si) {
    using JointIndex = pinocchio::JointIndex;
    const JointIndex nj = static_cast<JointIndex>(model.njoints);
    const Motion minus_g = -model.gravity;
    for (JointIndex i = 1; i < nj; ++i) {
      const JointInfo& J = info[i];
      const auto& jm = model.joints[i];
      auto& jd = data.joints[i];
      const JointIndex p = J.parent;
      // the joint's motion for hd: S hd where S is constant and the bias zero (every
      // joint a URDF gives), else from a second evaluation of the joint
      Motion vJd, cd;
      if (J.constant_s) {
        vJd = subspace_times(J.S, r.hd.data() + J.idx_v, J.nv);
        cd.setZero();
      } else {
        jm.calc(jd, r.q_pin, r.hd);
        vJd = jd.v();
        cd = jd.c();
      }
      jm.calc(jd, r.q_pin, r.hs);
      const pinocchio::SE3& X = data.liMi[i] = model.jointPlacements[i] * jd.M();
      const Mat6x* S = &J.S;
      if (!J.constant_s) {
        wk.S[i] = jd.S().matrix();
        S = &wk.S[i];
      }
      const Motion vJ = jd.v();
      Motion& v = data.v[i];
      v = vJ;
      if (p > 0) v += X.actInv(data.v[p]);
      Motion& a = data.a_gf[i];
      a = jd.c() + (v ^ vJ);
      a += subspace_times(*S, r.zd.data() + J.idx_v, J.nv);
      a += X.actInv(p > 0 ? data.a_gf[p] : minus_g);
      Motion& vd = wk.vd[i];
      vd = vJd;
      if (p > 0) vd += X.actInv(wk.vd[p]);
      Motion& ad = wk.ad[i];
      ad = cd + (vd ^ vJd);
      if (p > 0) ad += X.actInv(wk.ad[p]);
      Motion& w = wk.w[i];
      w = subspace_times(*S, si + J.idx_v, J.nv);
      if (p > 0) w += X.actInv(wk.w[p]);
      pinocchio::bodyRegressor(v, a, wk.B);
      pinocchio::bodyRegressor(vd, ad, wk.B0);
      wk.B -= wk.B0;
      const long col = 10 * (static_cast<long>(i) - 1);
      Eigen::Map<Eigen::Matrix<double, 10, 1>>(r.ys.data() + col).noalias() =
          wk.B.transpose() * w.toVector();
      data.f[i] = Force(Eigen::Matrix<double, 6, 1>(
          wk.B * Eigen::Map<const Eigen::Matrix<double, 10, 1>>(r.theta_full.data() + col)));
    }
    for (JointIndex i = nj - 1; i > 0; --i) {
      const JointInfo& J = info[i];
      const Mat6x& S = J.constant_s ? J.S : wk.S[i];
      if (J.nv == 1)  // a 1-dof joint: a dot product, not a dynamic-size product
        r.tau_y[J.idx_v] = S.col(0).dot(data.f[i].toVector());
      else
        Eigen::Map<Vec>(r.tau_y.data() + J.idx_v, J.nv).noalias() =
            S.transpose() * data.f[i].toVector();
      if (J.parent > 0) data.f[J.parent] += data.liMi[i].act(data.f[i]);
    }
  }

  // a joint term's column c (one entry, at row `row`, of value `value`): its share of
  // Y theta_hat and its entry of Y^T s
  static void add_term(Robot& r, size_t k, const IntVec& rows, const IntVec& cols, double value,
                       const double* si) {
    const long row = rows[k], c = cols[k];
    r.tau_y[row] = r.tau_y[row] + value * r.theta_full[c];
    r.ys[c] = si[row] * value;
  }

  // robot i's part of a stage: regressor, torque, estimate rate, forward dynamics
  void robot_stage(long i, int tid) {
    const double* q = X.data();
    const double* v = X.data() + nm;
    const double* z = X.data() + 2 * nm;
    const double* theta = X.data() + 3 * nm;
    double* dx = stage_dx;
    double* dtheta = dx + 3 * nm;
    Robot& r = robots[static_cast<size_t>(i)];
    const pinocchio::Model& model = models[static_cast<size_t>(r.mid)];
    pinocchio::Data& data = datas[static_cast<size_t>(r.mid)][static_cast<size_t>(tid)];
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
    // tau += Y theta_hat and ys = Y^T s, Y = Y(q, v, z, z') (polarized: body part
    // R(q, (v + z)/2, z') - R_0(q, (v - z)/2, 0)), without forming Y (slotine_li)
    for (long k = 0; k < r.p; ++k) r.theta_full[r.columns[k]] = theta[r.theta_offset + k];
    Work& wk = works[static_cast<size_t>(r.mid)][static_cast<size_t>(tid)];
    slotine_li(model, data, wk, joint_info[static_cast<size_t>(r.mid)], r, si);
    // the joint terms' columns (damping v, Coulomb tanh(v / v_f), armature z')
    for (size_t k = 0; k < r.damping_flat.size(); ++k)
      add_term(r, k, r.damping_row, r.damping_col, vi[r.damping_rows[k]], si);
    for (size_t k = 0; k < r.coulomb_flat.size(); ++k)
      add_term(r, k, r.coulomb_row, r.coulomb_col,
               std::tanh(vi[r.coulomb_rows[k]] * r.term_inv_vf), si);
    for (size_t k = 0; k < r.armature_flat.size(); ++k)
      add_term(r, k, r.armature_row, r.armature_col, zd[i * m + r.armature_rows[k]], si);
    for (long row = 0; row < m; ++row) ti[row] = ti[row] + r.tau_y[row];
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
    // the plant: a = aba(q, v, tau - friction + external torque)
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
    if (external_on) {
      const double* ext = external_tau.data() + i * m;
      for (long c = 0; c < m; ++c) r.tau_in[c] = r.tau_in[c] + ext[c];
    }
    pinocchio::aba(model, data, CRef(r.q_pin), CRef(r.vv), CRef(r.tau_in));
    double* dv = dx + nm + i * m;
    for (long c = 0; c < m; ++c) dv[c] = data.ddq[c];
  }

  void compute_energy() {
    for_robots([](void* k, long i, int tid) { static_cast<Kernel*>(k)->robot_energy(i, tid); });
  }

  void robot_energy(long i, int tid) {
    Robot& r = robots[static_cast<size_t>(i)];
    Eigen::Map<const Vec> si(s.data() + i * m, m);
    const size_t mid = static_cast<size_t>(r.mid);
    double e = pinocchio::computeKineticEnergy(models[mid], datas[mid][static_cast<size_t>(tid)],
                                               CRef(r.q_pin), CRef(si));
    double arm = 0.0;
    for (long c = 0; c < m; ++c) arm += r.armature_energy[c] * (s[i * m + c] * s[i * m + c]);
    energy[i] = e + 0.5 * arm;
  }

  void load(const double* x) { std::copy(x, x + size, X.begin()); }

  // one RK4 step from (t, x) of length h; k1 = f(t, x) already in k1
  void step(const double* x, double t, double h, int graph, double* out) {
    const double half = 0.5 * h;
    for (long k = 0; k < size; ++k) X[k] = k1[k] * half + x[k];
    evaluate(t + half, graph, k2.data());
    for (long k = 0; k < size; ++k) X[k] = k2[k] * half + x[k];
    evaluate(t + half, graph, k3.data());
    for (long k = 0; k < size; ++k) X[k] = k3[k] * h + x[k];
    evaluate(t + h, graph, k4.data());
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
  // x' at time t into dx, with tau, s, xi and the s energy of that stage into the arrays
  void derivative(Arr x, double t, int graph, Arr dx, Arr tau_out, Arr s_out, Arr xi_out,
                  Arr e_out) {
    check_graph(graph);
    load(mut_ptr(x, size, "x"));
    double* d = mut_ptr(dx, size, "dx");
    evaluate(t, graph, d);
    compute_energy();
    std::copy(tau.begin(), tau.end(), mut_ptr(tau_out, nm, "tau"));
    std::copy(s.begin(), s.end(), mut_ptr(s_out, nm, "s"));
    std::copy(nav_xi.begin() + nm, nav_xi.begin() + 2 * nm, mut_ptr(xi_out, nm, "xi"));
    std::copy(energy.begin(), energy.end(), mut_ptr(e_out, n, "energy"));
  }

  // the history sample at step boundary t, after derivative(x, t, graph, dx, ...) of the
  // same x: xi from that stage, xi' = v' + alpha v from dx (right) and dx_left (the old
  // graph's stage at a switch; None: the same as the right one)
  void push_history(double t, Arr dx, py::object dx_left) {
    if (!delayed) throw std::invalid_argument("push_history: the kernel has no delays");
    const double* d = mut_ptr(dx, size, "dx");
    if (dx_left.is_none()) {
      push_sample(t, d, nullptr);
    } else {
      Arr left = dx_left.cast<Arr>();
      push_sample(t, d, mut_ptr(left, size, "dx_left"));
    }
  }

  long history_count() const { return static_cast<long>(history.count()); }
  long history_bytes() const {
    return static_cast<long>(8 * (history.rows.capacity() + history.times.capacity()));
  }

  // one RK4 step of length h from (t, x) (k1 = f(t, x) given) into out
  void rk4(Arr x, double t, double h, int graph, Arr k1_in, Arr out) {
    check_graph(graph);
    const double* xp = mut_ptr(x, size, "x");
    const double* kp = mut_ptr(k1_in, size, "k1");
    std::copy(kp, kp + size, k1.begin());
    double* op = mut_ptr(out, size, "out");
    py::gil_scoped_release release;
    step(xp, t, h, graph, op);
  }

  // steps first..last-1 of length dt (the last cut at t_final), in place on x, with the
  // history sample at each step start when there are delays; returns the steps done: it
  // stops after the step where the state left (-1e10, 1e10) (or is NaN). With `every` > 0
  // it records the state at the start of every step st with st % every == 0 into sample
  // k, k + 1, ... of the recorder's arrays (t, q, v, tau, y, controller state, graph, s,
  // s energy); returns (steps done, samples written)
  std::pair<long, long> run_steps(double* xp, long first, long last, double dt, double t_final,
                                  int graph, long every, long k, long cap, double* pt,
                                  double* pq, double* pv, double* ptau, double* py_, double* px,
                                  long long* pg, double* ps, double* pe) {
    std::vector<double> next(static_cast<size_t>(size));
    long written = 0;
    for (long st = first; st < last; ++st) {
      const double t = static_cast<double>(st) * dt;
      const double t_end = std::min(static_cast<double>(st + 1) * dt, t_final);
      load(xp);
      evaluate(t, graph, k1.data());
      if (every > 0 && st % every == 0) {
        if (k + written >= cap) throw std::runtime_error("recorder full");
        const long kk = k + written;
        compute_energy();
        pt[kk] = t;
        std::copy(xp, xp + nm, pq + kk * nm);
        std::copy(xp + nm, xp + 2 * nm, pv + kk * nm);
        std::copy(tau.begin(), tau.end(), ptau + kk * nm);
        std::copy(nav_xi.begin() + nm, nav_xi.begin() + 2 * nm, py_ + kk * nm);
        std::copy(xp + 2 * nm, xp + size, px + kk * (size - 2 * nm));
        pg[kk] = graph;
        std::copy(s.begin(), s.end(), ps + kk * nm);
        std::copy(energy.begin(), energy.end(), pe + kk * n);
        ++written;
      }
      if (delayed) push_sample(t, k1.data(), nullptr);
      step(xp, t, t_end - t, graph, next.data());
      std::copy(next.begin(), next.end(), xp);
      for (long j = 0; j < size; ++j)
        if (!(xp[j] > -1e10 && xp[j] < 1e10)) return {st - first + 1, written};
      if ((st - first) % 16 == 15) {
        // Ctrl-C, SIGTERM, SIGHUP: their Python handlers run here, and what they raise
        // ends the run like in the numpy loop (the state is that of a finished step)
        py::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      }
    }
    return {last - first, written};
  }

  long run(Arr x, long first, long last, double dt, double t_final, int graph) {
    check_graph(graph);
    double* xp = mut_ptr(x, size, "x");
    py::gil_scoped_release release;
    return run_steps(xp, first, last, dt, t_final, graph, 0, 0, 0, nullptr, nullptr, nullptr,
                     nullptr, nullptr, nullptr, nullptr, nullptr, nullptr)
        .first;
  }

  std::pair<long, long> run_recording(Arr x, long first, long last, double dt, double t_final,
                                      int graph, long every, long k, Arr rt, Arr rq, Arr rv,
                                      Arr rtau, Arr ry, Arr rx, py::array_t<long long> rg,
                                      Arr rs, Arr re) {
    check_graph(graph);
    if (every < 1) throw std::invalid_argument("run_recording: every must be >= 1");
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
    py::gil_scoped_release release;
    return run_steps(xp, first, last, dt, t_final, graph, every, k, cap, pt, pq, pv, ptau, py_,
                     px, pg, ps, pe);
  }

  // the C++-only floor [s per RK4 step]: 4 stages x n robots x the Pinocchio work of a
  // robot on the last evaluated stage's inputs, best of `repeats` timings of `loops`
  // steps. mode 0: what the kernel runs (the Slotine-Li pass and aba); mode 1: two
  // computeJointTorqueRegressor calls and aba (forming Y, as the numpy kernel does)
  double pinocchio_floor(long loops, long repeats, int mode) {
    py::gil_scoped_release release;
    double best = 1e300;
    for (long rep = 0; rep < repeats; ++rep) {
      auto t0 = std::chrono::steady_clock::now();
      for (long l = 0; l < loops; ++l)
        for (int stage = 0; stage < 4; ++stage)
          for (long i = 0; i < n; ++i) {
            Robot& r = robots[static_cast<size_t>(i)];
            const size_t j = static_cast<size_t>(r.mid);
            if (mode == 0) {
              slotine_li(models[j], datas[j][0], works[j][0], joint_info[j], r, s.data() + i * m);
            } else {
              regressor(models[j], datas[j][0], r.q_pin, r.hs, r.zd);
              regressor(models0[j], datas0[j][0], r.q_pin, r.hd, r.zeros);
            }
            pinocchio::aba(models[j], datas[j][0], CRef(r.q_pin), CRef(r.vv), CRef(r.tau_in));
          }
      std::chrono::duration<double> d = std::chrono::steady_clock::now() - t0;
      best = std::min(best, d.count() / static_cast<double>(loops));
    }
    return best;
  }


 private:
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
      .def("set_delays", &Kernel::set_delays)
      .def("set_initial_history", &Kernel::set_initial_history)
      .def("set_external", &Kernel::set_external)
      .def("history_start", &Kernel::history_start)
      .def("push_history", &Kernel::push_history)
      .def_property_readonly("history_count", &Kernel::history_count)
      .def_property_readonly("history_bytes", &Kernel::history_bytes)
      .def("derivative", &Kernel::derivative)
      .def("rk4", &Kernel::rk4)
      .def("run", &Kernel::run)
      .def("run_recording", &Kernel::run_recording)
      .def("pinocchio_floor", &Kernel::pinocchio_floor)
      .def_property("threads", &Kernel::get_threads, &Kernel::set_threads);
}
