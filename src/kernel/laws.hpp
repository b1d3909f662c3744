// The shipped consensus laws in C++: each a small policy over the fleet's physics.
//
// A law says what robot i sends (signal, and its rate for the delay history) and what it
// does with the disagreement e_i (control: tau_i and the rate of its own state), for the
// closed loop (loop.hpp) to run. Each follows its numpy fleet form in
// lagcons/loops/laws/*.py operation by operation; the tests hold them equal to 1e-12.
// Arrays: q, v, a, tau are robot i's rows (m values, padded past its dof); y, e its k
// values; xc and dxc the whole controller block (a law knows where robot i's entries are).
#pragma once

#include <memory>
#include <stdexcept>
#include <vector>

#include "fleet.hpp"

namespace lagcons {

// A per-robot gain G_i: mode 0 g I, 1 diagonal, 2 full (lagcons.control.gains.FleetGain).
struct Gain {
  int mode = 0;
  double scalar = 0.0;
  std::vector<double> values;  // mode 1: the diagonal in x's layout; mode 2: matrices in turn

  // G_i x into out for robot i's block of d values: its diagonal at `off` (mode 1), its
  // (d, d) matrix at `moff` (mode 2)
  void apply(const double* x, double* out, long d, long off, long moff) const {
    if (mode == 0) {
      for (long c = 0; c < d; ++c) out[c] = x[c] * scalar;
    } else if (mode == 1) {
      for (long c = 0; c < d; ++c) out[c] = x[c] * values[static_cast<size_t>(off + c)];
    } else {
      const double* G = values.data() + moff;
      for (long r = 0; r < d; ++r) {
        double acc = 0.0;
        for (long c = 0; c < d; ++c) acc += G[r * d + c] * x[c];
        out[r] = acc;
      }
    }
  }
};

class Law {
 public:
  virtual ~Law() = default;
  long k = 0;                       // signal size
  long n_state = 0;                 // entries of the controller block
  std::vector<long> output_widths;  // per robot, each output's values (recorded samples)

  virtual void signal(long i, const double* q, const double* v, const double* xc,
                      double* y) const = 0;
  virtual void signal_rate(long i, const double* q, const double* v, const double* xc,
                           const double* a, const double* dxc, double* out) const = 0;
  virtual void control(long i, int tid, double t, const double* q, const double* v,
                       const double* xc, const double* e, double* tau, double* dxc) = 0;
  // output o of robot i into out[o] + i * output_widths[o]
  virtual void outputs(long i, int tid, const double* q, const double* v, const double* xc,
                       const double* e, double* const* out) {}
  // thread slots the closed loop runs with (a law with a model of its own follows)
  virtual void set_threads(int slots) {}
};

// What the two adaptive laws share: alpha, K_i on the joints, Gamma_i on theta_hat, and
// per-robot scratch (a robot is evaluated by one thread at a time)
class AdaptiveLaw : public Law {
 public:
  AdaptiveLaw(std::shared_ptr<FleetModel> fleet, double alpha, Gain K, Gain Gamma)
      : fleet_(std::move(fleet)), alpha_(alpha), K_(std::move(K)), Gamma_(std::move(Gamma)) {
    const FleetModel& f = *fleet_;
    const size_t n = static_cast<size_t>(f.n);
    k_off_.assign(n, 0);
    g_off_.assign(n, 0);
    for (size_t i = 1; i < n; ++i) {
      k_off_[i] = k_off_[i - 1] + f.dof[i - 1] * f.dof[i - 1];
      g_off_[i] = g_off_[i - 1] + f.p[i - 1] * f.p[i - 1];
    }
    scratch_.resize(n);
    for (size_t i = 0; i < n; ++i) {
      Scratch& s = scratch_[i];
      for (auto* b : {&s.zeta, &s.zeta_dot, &s.s, &s.ks, &s.y_theta})
        b->assign(static_cast<size_t>(f.m), 0.0);
      s.y_s.assign(static_cast<size_t>(f.p[i]), 0.0);
      s.g.assign(static_cast<size_t>(f.p[i]), 0.0);
    }
    output_widths = {f.m, 1};
  }

 protected:
  struct Scratch {
    std::vector<double> zeta, zeta_dot, s, ks, y_theta, y_s, g;
  };

  // tau = Y(q, v, zeta, zeta') theta - K s, dtheta = -Gamma Y^T s (from the scratch's
  // zeta, zeta_dot and s; theta_hat and its rate at `theta` / `dtheta`)
  void adapt(long i, int tid, const double* q, const double* v, const double* theta,
             double* tau, double* dtheta) {
    FleetModel& f = *fleet_;
    Scratch& w = scratch_[static_cast<size_t>(i)];
    const long d = f.dof[static_cast<size_t>(i)];
    f.slotine_li(i, tid, q, v, w.zeta.data(), w.zeta_dot.data(), theta, w.s.data(),
                 w.y_theta.data(), w.y_s.data());
    K_.apply(w.s.data(), w.ks.data(), d, i * f.m, k_off_[static_cast<size_t>(i)]);
    for (long c = 0; c < d; ++c) tau[c] = w.y_theta[c] - w.ks[c];  // (5): -K s + Y theta
    for (long c = d; c < f.m; ++c) tau[c] = 0.0;
    const long p = f.p[static_cast<size_t>(i)];
    Gamma_.apply(w.y_s.data(), w.g.data(), p, f.theta_offset[static_cast<size_t>(i)],
                 g_off_[static_cast<size_t>(i)]);
    for (long c = 0; c < p; ++c) dtheta[c] = -w.g[c];  // (5): -Gamma Y^T s
  }

  // s and s^T M s / 2 from the scratch's s (the last control of robot i, or given)
  void record_s(long i, int tid, const double* q, const double* s, double* const* out) {
    FleetModel& f = *fleet_;
    std::copy(s, s + f.m, out[0] + i * f.m);
    out[1][i] = f.kinetic_energy(i, tid, q, s);
  }

  std::shared_ptr<FleetModel> fleet_;
  double alpha_;
  Gain K_, Gamma_;
  std::vector<long> k_off_, g_off_;
  std::vector<Scratch> scratch_;
};

// The paper's law, eqs. (3)-(5): y = xi = v + alpha q; state (z (m), theta_hat (p_i));
// z' = -alpha v - e, s = v - z, tau = -K s + Y(q, v, z, z') theta_hat,
// theta_hat' = -Gamma Y^T s (lagcons/loops/laws/dynamic_feedback.py)
class DynamicFeedback : public AdaptiveLaw {
 public:
  DynamicFeedback(std::shared_ptr<FleetModel> fleet, double alpha, Gain K, Gain Gamma)
      : AdaptiveLaw(std::move(fleet), alpha, std::move(K), std::move(Gamma)) {
    k = fleet_->m;
    n_state = fleet_->n * fleet_->m + fleet_->n_theta;
  }
  void signal(long i, const double* q, const double* v, const double* xc,
              double* y) const override {
    for (long c = 0; c < k; ++c) y[c] = v[c] + alpha_ * q[c];  // (14)
  }
  void signal_rate(long i, const double* q, const double* v, const double* xc, const double* a,
                   const double* dxc, double* out) const override {
    for (long c = 0; c < k; ++c) out[c] = a[c] + alpha_ * v[c];
  }
  void control(long i, int tid, double t, const double* q, const double* v, const double* xc,
               const double* e, double* tau, double* dxc) override {
    const FleetModel& f = *fleet_;
    const long m = f.m;
    Scratch& w = scratch_[static_cast<size_t>(i)];
    const double* z = xc + i * m;
    double* dz = dxc + i * m;
    for (long c = 0; c < m; ++c) {
      w.zeta[c] = z[c];
      w.zeta_dot[c] = -alpha_ * v[c] - e[c];  // (3), (21), (25)
      w.s[c] = v[c] - z[c];                   // (4)
      dz[c] = w.zeta_dot[c];
    }
    const long th = f.n * m + f.theta_offset[static_cast<size_t>(i)];
    adapt(i, tid, q, v, xc + th, tau, dxc + th);
  }
  void outputs(long i, int tid, const double* q, const double* v, const double* xc,
               const double* e, double* const* out) override {
    Scratch& w = scratch_[static_cast<size_t>(i)];
    const double* z = xc + i * fleet_->m;
    for (long c = 0; c < fleet_->m; ++c) w.s[c] = v[c] - z[c];
    record_s(i, tid, q, w.s.data(), out);
  }
};

// The static Slotine-Li design: y = (q, v); q_r' = -alpha e_q, q_r'' = -alpha e_v,
// s = v - q_r', tau = -K s + Y(q, v, q_r', q_r'') theta_hat, theta_hat' = -Gamma Y^T s
// (lagcons/loops/laws/static_feedback.py)
class StaticFeedback : public AdaptiveLaw {
 public:
  StaticFeedback(std::shared_ptr<FleetModel> fleet, double alpha, Gain K, Gain Gamma)
      : AdaptiveLaw(std::move(fleet), alpha, std::move(K), std::move(Gamma)) {
    k = 2 * fleet_->m;
    n_state = fleet_->n_theta;
  }
  void signal(long i, const double* q, const double* v, const double* xc,
              double* y) const override {
    const long m = fleet_->m;
    std::copy(q, q + m, y);
    std::copy(v, v + m, y + m);
  }
  void signal_rate(long i, const double* q, const double* v, const double* xc, const double* a,
                   const double* dxc, double* out) const override {
    const long m = fleet_->m;
    std::copy(v, v + m, out);
    std::copy(a, a + m, out + m);
  }
  void control(long i, int tid, double t, const double* q, const double* v, const double* xc,
               const double* e, double* tau, double* dxc) override {
    const FleetModel& f = *fleet_;
    const long m = f.m;
    Scratch& w = scratch_[static_cast<size_t>(i)];
    for (long c = 0; c < m; ++c) {
      w.zeta[c] = -alpha_ * e[c];          // q_r'
      w.zeta_dot[c] = -alpha_ * e[m + c];  // q_r''
      w.s[c] = v[c] - w.zeta[c];
    }
    const long th = f.theta_offset[static_cast<size_t>(i)];
    adapt(i, tid, q, v, xc + th, tau, dxc + th);
  }
  void outputs(long i, int tid, const double* q, const double* v, const double* xc,
               const double* e, double* const* out) override {
    Scratch& w = scratch_[static_cast<size_t>(i)];
    for (long c = 0; c < fleet_->m; ++c) w.s[c] = v[c] + alpha_ * e[c];
    record_s(i, tid, q, w.s.data(), out);
  }
};

// PD consensus: y = q, tau = g_hat(q) - Kd v - Kp e, no state; g_hat from a fleet of
// gravity models, or none (lagcons/loops/laws/pd.py)
class PD : public Law {
 public:
  PD(std::shared_ptr<FleetModel> fleet, Gain Kp, Gain Kd, std::shared_ptr<FleetModel> gravity)
      : fleet_(std::move(fleet)), Kp_(std::move(Kp)), Kd_(std::move(Kd)), gravity_(std::move(gravity)) {
    const FleetModel& f = *fleet_;
    if (gravity_ && (gravity_->n != f.n || gravity_->m != f.m || gravity_->dof != f.dof))
      throw std::invalid_argument("PD: the gravity models must match the fleet's robots and dofs");
    k = f.m;
    n_state = 0;
    off_.assign(static_cast<size_t>(f.n), 0);
    for (size_t i = 1; i < off_.size(); ++i) off_[i] = off_[i - 1] + f.dof[i - 1] * f.dof[i - 1];
    scratch_.resize(static_cast<size_t>(f.n));
    for (auto& s : scratch_) s.assign(static_cast<size_t>(2 * f.m), 0.0);
  }
  void signal(long i, const double* q, const double* v, const double* xc,
              double* y) const override {
    std::copy(q, q + k, y);
  }
  void signal_rate(long i, const double* q, const double* v, const double* xc, const double* a,
                   const double* dxc, double* out) const override {
    std::copy(v, v + k, out);
  }
  void control(long i, int tid, double t, const double* q, const double* v, const double* xc,
               const double* e, double* tau, double* dxc) override {
    const FleetModel& f = *fleet_;
    const long m = f.m, d = f.dof[static_cast<size_t>(i)];
    std::vector<double>& w = scratch_[static_cast<size_t>(i)];
    Kd_.apply(v, w.data(), d, i * m, off_[static_cast<size_t>(i)]);
    Kp_.apply(e, w.data() + m, d, i * m, off_[static_cast<size_t>(i)]);
    for (long c = 0; c < d; ++c) tau[c] = -w[c] - w[m + c];
    for (long c = d; c < m; ++c) tau[c] = 0.0;
    if (gravity_) {
      gravity_->gravity(i, tid, q, w.data());
      for (long c = 0; c < d; ++c) tau[c] = tau[c] + w[c];
    }
  }
  void set_threads(int slots) override {
    if (gravity_) gravity_->set_threads(slots, false);
  }

 private:
  std::shared_ptr<FleetModel> fleet_;
  Gain Kp_, Kd_;
  std::shared_ptr<FleetModel> gravity_;
  std::vector<long> off_;
  std::vector<std::vector<double>> scratch_;
};

}  // namespace lagcons
