// A fleet's robots and their rigid-body physics (Pinocchio behind a narrow interface).
//
// Every per-robot function takes robot i's rows: q, v, ... point at its dof_i values
// (a row of a padded (n, m) array); outputs are written likewise. `tid` is the calling
// thread's slot (each has its own Pinocchio Data per model): calls for different robots
// may run on different threads at once, calls for one robot may not. This header does
// not include Pinocchio: fleet.cpp is the one translation unit that compiles it.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pool.hpp"

namespace lagcons {

using IntVec = std::vector<long>;

// The version of the Pinocchio the kernel was built against ("4.1.0").
std::string pinocchio_version();

// What Python says of one robot (lagcons.fleet.compiled_physics builds it from a Robot).
struct RobotSpec {
  std::string model_text;  // the reduced Pinocchio model, serialized (saveToString)
  long dof = 0;            // nv
  long p = 0;              // base parameters
  long theta_offset = 0;   // where robot i's parameters start in the fleet's flat theta
  IntVec columns;          // the base parameters' columns among the full ones
  long n_body = 0;         // 10 per body, Pinocchio's order
  long p_full = 0;         // n_body + joint terms
  // joint terms of the regressor: entry `flat` of the row-major (dof, p_full) full
  // regressor is v[rows] (damping), tanh(v[rows] / v_f) (Coulomb), zeta'[rows] (armature)
  IntVec damping_rows, damping_flat, coulomb_rows, coulomb_flat, armature_rows, armature_flat;
  double term_friction_velocity = 1.0;
  // Pinocchio's q: q_pin[plain_q] = q[plain_v]; cos/sin of q[cont_v] at cos_q / sin_q
  IntVec plain_q, plain_v, cos_q, sin_q, cont_v;
  // the plant's joint friction D v + F_c tanh(v inv_vf), and the rotor term the kinetic
  // energy adds where Pinocchio's leaves it out (0.5 armature_energy v^2)
  std::vector<double> D, Fc, inv_vf, armature_energy;
  std::vector<double> base_placement;  // 4x4 row-major, the base in the world
};

class FleetModel {
 public:
  FleetModel(const std::vector<RobotSpec>& specs, long stride);
  ~FleetModel();
  FleetModel(const FleetModel&) = delete;
  FleetModel& operator=(const FleetModel&) = delete;

  long n = 0;        // robots
  long m = 0;        // the row stride of joint arrays (the largest dof)
  long n_theta = 0;  // parameters of the fleet
  std::vector<long> dof, p, theta_offset;
  bool has_friction = false;

  // Threads: `slots` Pinocchio Data per model (>= 1); a pool of slots - 1 workers when
  // `pool` (the closed loop and the batched calls share it).
  void set_threads(int slots, bool pool = true);
  int threads() const { return slots_; }
  // fn(ctx, i, tid) for every robot, across the pool when there is one
  void for_robots(Pool::Fn fn, void* ctx);

  // --- per robot ---------------------------------------------------------------------
  // Y theta (into y_theta, dof) and Y^T s (into y_s, p) with Y = Y(q, v, zeta, zeta') the
  // Slotine-Li regressor, theta robot i's p base parameters; either output may be null
  // (then its input is not read). One O(n) pass, Y never formed.
  void slotine_li(long i, int tid, const double* q, const double* v, const double* zeta,
                  const double* zeta_dot, const double* theta, const double* s,
                  double* y_theta, double* y_s);
  // a = M^-1 (tau - friction(v) - C v - g): forward dynamics with joint friction
  void forward_dynamics(long i, int tid, const double* q, const double* v, const double* tau,
                        double* a);
  void gravity(long i, int tid, const double* q, double* g);
  // C(q, v) v
  void coriolis(long i, int tid, const double* q, const double* v, double* out);
  // M a + C v + g + friction
  void inverse_dynamics(long i, int tid, const double* q, const double* v, const double* a,
                        double* tau);
  // M(q) into out (dof x dof, row stride `ld`)
  void mass_matrix(long i, int tid, const double* q, double* out, long ld);
  // M(q)^-1 b
  void mass_solve(long i, int tid, const double* q, const double* b, double* out);
  // v^T M v / 2 (armature included)
  double kinetic_energy(long i, int tid, const double* q, const double* v);
  void friction(long i, const double* v, double* out) const;
  // frame `frame` of robot i in the world: placement (4x4 row-major), Jacobian (6 x dof,
  // row stride `ld`, world-aligned: linear then angular), J' v (6)
  long frame_id(long i, const std::string& name) const;
  void frame_placement(long i, int tid, const double* q, long frame, double* out);
  void frame_jacobian(long i, int tid, const double* q, long frame, double* out, long ld);
  void frame_bias(long i, int tid, const double* q, const double* v, long frame, double* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int slots_ = 1;
  std::unique_ptr<Pool> pool_;
};

}  // namespace lagcons
