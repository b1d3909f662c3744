// The fleet's rigid-body physics on Pinocchio (fleet.hpp): the one translation unit that
// includes Pinocchio. The Slotine-Li pass gives Y theta and Y^T s in O(n) without forming
// Y; the rest are Pinocchio's algorithms on each robot's reduced model.
#include "fleet.hpp"

#include <cmath>
#include <map>
#include <stdexcept>

#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/energy.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
#include "pinocchio/algorithm/kinematics.hpp"
#include "pinocchio/algorithm/regressor.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/serialization.hpp"

namespace lagcons {

namespace {

using Vec = Eigen::VectorXd;
// aba and the kinetic energy are instantiated in libpinocchio_default for Ref arguments:
// calling them with Refs uses the library's code (the one the Python bindings run)
// instead of a second, slower instantiation here
using CRef = Eigen::Ref<const Vec>;
using Motion = pinocchio::Motion;
using Force = pinocchio::Force;
using Mat6x = Eigen::Matrix<double, 6, Eigen::Dynamic>;
using JointIndex = pinocchio::JointIndex;

// A joint of a model: where its velocities sit, its parent, its motion subspace S in its
// own frame (constant, with a zero bias c, for every joint a URDF can give: revolute,
// continuous, prismatic; checked at a random state; recomputed per stage otherwise)
struct JointInfo {
  long idx_v = 0, nv = 0;
  JointIndex parent = 0;
  bool constant_s = true;
  Mat6x S;
};

std::vector<JointInfo> describe_joints(const pinocchio::Model& model) {
  std::vector<JointInfo> out(static_cast<size_t>(model.njoints));
  pinocchio::Data data(model);
  const Vec q0 = pinocchio::neutral(model);
  for (JointIndex i = 1; i < static_cast<JointIndex>(model.njoints); ++i) {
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

// Per (model, thread slot): Pinocchio's Data and the Slotine-Li pass's motions
struct Work {
  pinocchio::Data data;
  pinocchio::container::aligned_vector<Motion> vd, ad, w;
  std::vector<Mat6x> S;  // per stage, for joints whose S varies
  Eigen::Matrix<double, 6, 10> B, B0;
  explicit Work(const pinocchio::Model& model)
      : data(model),
        vd(static_cast<size_t>(model.njoints), Motion::Zero()),
        ad(static_cast<size_t>(model.njoints), Motion::Zero()),
        w(static_cast<size_t>(model.njoints), Motion::Zero()),
        S(static_cast<size_t>(model.njoints)) {}
};

struct Robot {
  long mid = 0;  // its model (robots of one URDF share it)
  RobotSpec spec;
  IntVec damping_row, damping_col, coulomb_row, coulomb_col, armature_row, armature_col;
  bool continuous = false;
  Eigen::Matrix3d base_R = Eigen::Matrix3d::Identity();
  Eigen::Matrix4d base = Eigen::Matrix4d::Identity();
  // work (one thread at a time per robot)
  std::vector<double> theta_full, ys, tau_y;
  Vec q_pin, hs, hd, zd, vv, tau_in;
};

}  // namespace

std::string pinocchio_version() { return PINOCCHIO_VERSION; }

struct FleetModel::Impl {
  std::map<std::string, long> model_ids;
  std::vector<pinocchio::Model> models;
  std::vector<std::vector<JointInfo>> joints;  // per model
  std::vector<std::vector<Work>> works;        // per model and slot
  std::vector<Robot> robots;

  Robot& robot(long i) { return robots[static_cast<size_t>(i)]; }
  const pinocchio::Model& model(const Robot& r) const { return models[static_cast<size_t>(r.mid)]; }
  Work& work(const Robot& r, int tid) {
    return works[static_cast<size_t>(r.mid)][static_cast<size_t>(tid)];
  }

  // Pinocchio's configuration of robot r from its joint positions q (dof)
  static void load_q(Robot& r, const double* q) {
    const RobotSpec& s = r.spec;
    if (r.continuous) {
      for (size_t k = 0; k < s.plain_q.size(); ++k) r.q_pin[s.plain_q[k]] = q[s.plain_v[k]];
      for (size_t k = 0; k < s.cos_q.size(); ++k) {
        r.q_pin[s.cos_q[k]] = std::cos(q[s.cont_v[k]]);
        r.q_pin[s.sin_q[k]] = std::sin(q[s.cont_v[k]]);
      }
    } else {
      for (long c = 0; c < s.dof; ++c) r.q_pin[c] = q[c];
    }
  }

  // The body part of Y theta into r.tau_y and of Y^T s into r.ys[0, n_body), with
  // Y = R(q, hs, z') - R_0(q, hd, 0) (Pinocchio's joint torque regressor with and without
  // gravity, hs = (v + zeta)/2, hd = (v - zeta)/2), in O(n) without forming Y. One forward
  // pass gives each body j its velocity and gravity-biased acceleration for (hs, z'), those
  // for (hd, 0), and w_j, its velocity for joint rates s; with B_j = bodyRegressor(hs
  // motion) - bodyRegressor(hd motion), body j's columns of Y are S_i^T X*_{i<-j} B_j for
  // its ancestors i, so s^T Y_j = w_j^T B_j and Y theta = the torques of the body forces
  // f_j = B_j theta_j summed down the tree (one backward pass of 6-vectors).
  void pass(Robot& r, int tid, const double* s, bool want_theta, bool want_s) {
    const pinocchio::Model& m = model(r);
    Work& wk = work(r, tid);
    pinocchio::Data& data = wk.data;
    const std::vector<JointInfo>& info = joints[static_cast<size_t>(r.mid)];
    const JointIndex nj = static_cast<JointIndex>(m.njoints);
    const Motion minus_g = -m.gravity;
    for (JointIndex i = 1; i < nj; ++i) {
      const JointInfo& J = info[i];
      const auto& jm = m.joints[i];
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
      const pinocchio::SE3& X = data.liMi[i] = m.jointPlacements[i] * jd.M();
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
      pinocchio::bodyRegressor(v, a, wk.B);
      pinocchio::bodyRegressor(vd, ad, wk.B0);
      wk.B -= wk.B0;
      const long col = 10 * (static_cast<long>(i) - 1);
      if (want_s) {
        Motion& w = wk.w[i];
        w = subspace_times(*S, s + J.idx_v, J.nv);
        if (p > 0) w += X.actInv(wk.w[p]);
        Eigen::Map<Eigen::Matrix<double, 10, 1>>(r.ys.data() + col).noalias() =
            wk.B.transpose() * w.toVector();
      }
      if (want_theta)
        data.f[i] = Force(Eigen::Matrix<double, 6, 1>(
            wk.B * Eigen::Map<const Eigen::Matrix<double, 10, 1>>(r.theta_full.data() + col)));
    }
    if (!want_theta) return;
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
};

FleetModel::FleetModel(const std::vector<RobotSpec>& specs, long stride)
    : impl_(std::make_unique<Impl>()) {
  n = static_cast<long>(specs.size());
  m = stride;
  Impl& im = *impl_;
  for (const RobotSpec& spec : specs) {
    auto found = im.model_ids.find(spec.model_text);
    long mid;
    if (found == im.model_ids.end()) {
      pinocchio::Model model;
      model.loadFromString(spec.model_text);
      mid = static_cast<long>(im.models.size());
      im.model_ids[spec.model_text] = mid;
      im.models.push_back(model);
      im.joints.push_back(describe_joints(model));
      im.works.emplace_back(1, Work(model));
    } else {
      mid = found->second;
    }
    const pinocchio::Model& model = im.models[static_cast<size_t>(mid)];
    const long i = static_cast<long>(im.robots.size());
    if (model.nv != spec.dof || spec.dof > stride)
      throw std::invalid_argument("robot " + std::to_string(i) + ": nv = " +
                                  std::to_string(model.nv) + ", dof = " +
                                  std::to_string(spec.dof) + ", stride " + std::to_string(stride));
    if (static_cast<long>(spec.columns.size()) != spec.p)
      throw std::invalid_argument("robot " + std::to_string(i) + ": columns must have p entries");
    for (const auto* v : {&spec.D, &spec.Fc, &spec.inv_vf, &spec.armature_energy})
      if (static_cast<long>(v->size()) != spec.dof)
        throw std::invalid_argument("robot " + std::to_string(i) +
                                    ": friction and armature vectors must have dof entries");
    im.robots.emplace_back();
    Robot& r = im.robots.back();
    r.mid = mid;
    r.spec = spec;
    r.continuous = !spec.cos_q.empty();
    auto split = [&](const IntVec& flat, IntVec& row, IntVec& col) {
      for (long f : flat) {
        row.push_back(f / spec.p_full);
        col.push_back(f % spec.p_full);
      }
    };
    split(spec.damping_flat, r.damping_row, r.damping_col);
    split(spec.coulomb_flat, r.coulomb_row, r.coulomb_col);
    split(spec.armature_flat, r.armature_row, r.armature_col);
    IntVec term_cols(r.damping_col);
    term_cols.insert(term_cols.end(), r.coulomb_col.begin(), r.coulomb_col.end());
    term_cols.insert(term_cols.end(), r.armature_col.begin(), r.armature_col.end());
    std::sort(term_cols.begin(), term_cols.end());
    if (std::adjacent_find(term_cols.begin(), term_cols.end()) != term_cols.end() ||
        (!term_cols.empty() && (term_cols.front() < spec.n_body || term_cols.back() >= spec.p_full)))
      throw std::invalid_argument("robot " + std::to_string(i) +
                                  ": joint-term columns must be distinct, after the body columns");
    for (long c : spec.columns)
      if (c < 0 || c >= spec.p_full)
        throw std::invalid_argument("robot " + std::to_string(i) + ": a column out of range");
    if (spec.base_placement.size() == 16) {
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) r.base(a, b) = spec.base_placement[static_cast<size_t>(4 * a + b)];
      r.base_R = r.base.topLeftCorner<3, 3>();
    }
    r.theta_full.assign(static_cast<size_t>(spec.p_full), 0.0);
    r.ys.assign(static_cast<size_t>(spec.p_full), 0.0);
    r.tau_y.assign(static_cast<size_t>(spec.dof), 0.0);
    r.q_pin = Vec::Zero(model.nq);
    for (auto* v : {&r.hs, &r.hd, &r.zd, &r.vv, &r.tau_in}) *v = Vec::Zero(spec.dof);
    dof.push_back(spec.dof);
    p.push_back(spec.p);
    theta_offset.push_back(spec.theta_offset);
    n_theta = std::max(n_theta, spec.theta_offset + spec.p);
    for (long c = 0; c < spec.dof; ++c)
      if (spec.D[static_cast<size_t>(c)] != 0.0 || spec.Fc[static_cast<size_t>(c)] != 0.0)
        has_friction = true;
  }
}

FleetModel::~FleetModel() { pool_.reset(); }

void FleetModel::set_threads(int slots, bool pool) {
  if (slots < 1) throw std::invalid_argument("threads must be >= 1, got " + std::to_string(slots));
  pool_.reset();
  Impl& im = *impl_;
  for (size_t j = 0; j < im.models.size(); ++j)
    if (static_cast<int>(im.works[j].size()) < slots)
      im.works[j].resize(static_cast<size_t>(slots), Work(im.models[j]));
  slots_ = slots;
  if (pool && slots > 1) pool_ = std::make_unique<Pool>(slots - 1);
}

void FleetModel::for_robots(Pool::Fn fn, void* ctx) {
  if (pool_) {
    pool_->run(n, fn, ctx);
  } else {
    for (long i = 0; i < n; ++i) fn(ctx, i, 0);
  }
}

void FleetModel::slotine_li(long i, int tid, const double* q, const double* v, const double* zeta,
                            const double* zeta_dot, const double* theta, const double* s,
                            double* y_theta, double* y_s) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const RobotSpec& sp = r.spec;
  const long d = sp.dof;
  Impl::load_q(r, q);
  for (long c = 0; c < d; ++c) {
    r.hs[c] = 0.5 * v[c] + 0.5 * zeta[c];
    r.hd[c] = 0.5 * v[c] - 0.5 * zeta[c];
    r.zd[c] = zeta_dot[c];
  }
  const bool want_theta = y_theta != nullptr;
  const bool want_s = y_s != nullptr;
  if (want_theta)
    for (long k = 0; k < sp.p; ++k) r.theta_full[sp.columns[k]] = theta[k];
  im.pass(r, tid, s, want_theta, want_s);
  // the joint terms' columns (damping v, Coulomb tanh(v / v_f), armature zeta'): their
  // share of Y theta and their entry of Y^T s
  auto term = [&](size_t k, const IntVec& rows, const IntVec& cols, double value) {
    const long row = rows[k], c = cols[k];
    if (want_theta) r.tau_y[row] = r.tau_y[row] + value * r.theta_full[c];
    if (want_s) r.ys[c] = s[row] * value;
  };
  for (size_t k = 0; k < sp.damping_flat.size(); ++k)
    term(k, r.damping_row, r.damping_col, v[sp.damping_rows[k]]);
  const double inv_vf = 1.0 / sp.term_friction_velocity;
  for (size_t k = 0; k < sp.coulomb_flat.size(); ++k)
    term(k, r.coulomb_row, r.coulomb_col, std::tanh(v[sp.coulomb_rows[k]] * inv_vf));
  for (size_t k = 0; k < sp.armature_flat.size(); ++k)
    term(k, r.armature_row, r.armature_col, zeta_dot[sp.armature_rows[k]]);
  if (want_theta) std::copy(r.tau_y.begin(), r.tau_y.end(), y_theta);
  if (want_s)
    for (long k = 0; k < sp.p; ++k) y_s[k] = r.ys[sp.columns[k]];
}

void FleetModel::friction(long i, const double* v, double* out) const {
  const RobotSpec& sp = impl_->robots[static_cast<size_t>(i)].spec;
  for (long c = 0; c < sp.dof; ++c) {
    double e = std::tanh(v[c] * sp.inv_vf[c]) * sp.Fc[c];
    out[c] = e + v[c] * sp.D[c];
  }
}

void FleetModel::forward_dynamics(long i, int tid, const double* q, const double* v,
                                  const double* tau, double* a) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const RobotSpec& sp = r.spec;
  Impl::load_q(r, q);
  for (long c = 0; c < sp.dof; ++c) r.vv[c] = v[c];
  if (has_friction) {
    for (long c = 0; c < sp.dof; ++c) {
      double e = std::tanh(v[c] * sp.inv_vf[c]) * sp.Fc[c];
      e = e + v[c] * sp.D[c];
      r.tau_in[c] = tau[c] - e;
    }
  } else {
    for (long c = 0; c < sp.dof; ++c) r.tau_in[c] = tau[c];
  }
  pinocchio::Data& data = im.work(r, tid).data;
  // the world convention: 15 % fewer instructions than the local one on UR5 (callgrind),
  // the same accelerations to rounding
  pinocchio::aba(im.model(r), data, CRef(r.q_pin), CRef(r.vv), CRef(r.tau_in),
                 pinocchio::Convention::WORLD);
  for (long c = 0; c < sp.dof; ++c) a[c] = data.ddq[c];
}

void FleetModel::gravity(long i, int tid, const double* q, double* g) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  Impl::load_q(r, q);
  pinocchio::Data& data = im.work(r, tid).data;
  const Vec& out = pinocchio::computeGeneralizedGravity(im.model(r), data, r.q_pin);
  for (long c = 0; c < r.spec.dof; ++c) g[c] = out[c];
}

void FleetModel::coriolis(long i, int tid, const double* q, const double* v, double* out) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  Impl::load_q(r, q);
  for (long c = 0; c < r.spec.dof; ++c) r.vv[c] = v[c];
  pinocchio::Data& data = im.work(r, tid).data;
  const Vec nle = pinocchio::nonLinearEffects(im.model(r), data, r.q_pin, r.vv);
  const Vec& g = pinocchio::computeGeneralizedGravity(im.model(r), data, r.q_pin);
  for (long c = 0; c < r.spec.dof; ++c) out[c] = nle[c] - g[c];
}

void FleetModel::inverse_dynamics(long i, int tid, const double* q, const double* v,
                                  const double* a, double* tau) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const long d = r.spec.dof;
  Impl::load_q(r, q);
  for (long c = 0; c < d; ++c) {
    r.vv[c] = v[c];
    r.zd[c] = a[c];
  }
  pinocchio::Data& data = im.work(r, tid).data;
  const Vec& out = pinocchio::rnea(im.model(r), data, r.q_pin, r.vv, r.zd);
  std::vector<double> fr(static_cast<size_t>(d));
  friction(i, v, fr.data());
  for (long c = 0; c < d; ++c) tau[c] = out[c] + fr[static_cast<size_t>(c)];
}

void FleetModel::mass_matrix(long i, int tid, const double* q, double* out, long ld) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const long d = r.spec.dof;
  Impl::load_q(r, q);
  pinocchio::Data& data = im.work(r, tid).data;
  pinocchio::crba(im.model(r), data, r.q_pin);
  for (long a = 0; a < d; ++a)
    for (long b = 0; b < d; ++b) out[a * ld + b] = a <= b ? data.M(a, b) : data.M(b, a);
}

void FleetModel::mass_solve(long i, int tid, const double* q, const double* b, double* out) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const long d = r.spec.dof;
  Impl::load_q(r, q);
  pinocchio::Data& data = im.work(r, tid).data;
  pinocchio::crba(im.model(r), data, r.q_pin);
  Eigen::MatrixXd M = data.M.selfadjointView<Eigen::Upper>();
  const Vec x = M.ldlt().solve(Eigen::Map<const Vec>(b, d));
  for (long c = 0; c < d; ++c) out[c] = x[c];
}

double FleetModel::kinetic_energy(long i, int tid, const double* q, const double* v) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const RobotSpec& sp = r.spec;
  Impl::load_q(r, q);
  Eigen::Map<const Vec> vi(v, sp.dof);
  double e = pinocchio::computeKineticEnergy(im.model(r), im.work(r, tid).data, CRef(r.q_pin),
                                             CRef(vi));
  double arm = 0.0;
  for (long c = 0; c < sp.dof; ++c) arm += sp.armature_energy[c] * (v[c] * v[c]);
  return e + 0.5 * arm;
}

long FleetModel::frame_id(long i, const std::string& name) const {
  const Robot& r = impl_->robots[static_cast<size_t>(i)];
  const pinocchio::Model& m = impl_->model(r);
  if (!m.existFrame(name))
    throw std::invalid_argument("robot " + std::to_string(i) + " has no frame '" + name + "'");
  return static_cast<long>(m.getFrameId(name));
}

void FleetModel::frame_placement(long i, int tid, const double* q, long frame, double* out) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  Impl::load_q(r, q);
  pinocchio::Data& data = im.work(r, tid).data;
  pinocchio::framesForwardKinematics(im.model(r), data, r.q_pin);
  const Eigen::Matrix4d T = r.base * data.oMf[static_cast<size_t>(frame)].toHomogeneousMatrix();
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) out[4 * a + b] = T(a, b);
}

void FleetModel::frame_jacobian(long i, int tid, const double* q, long frame, double* out, long ld) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const long d = r.spec.dof;
  Impl::load_q(r, q);
  pinocchio::Data& data = im.work(r, tid).data;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, d);
  pinocchio::computeFrameJacobian(im.model(r), data, r.q_pin, static_cast<pinocchio::FrameIndex>(frame),
                                  pinocchio::LOCAL_WORLD_ALIGNED, J);
  Eigen::Matrix<double, 6, Eigen::Dynamic> W(6, d);
  W.topRows<3>() = r.base_R * J.topRows<3>();
  W.bottomRows<3>() = r.base_R * J.bottomRows<3>();
  for (int a = 0; a < 6; ++a)
    for (long b = 0; b < d; ++b) out[a * ld + b] = W(a, b);
}

void FleetModel::frame_bias(long i, int tid, const double* q, const double* v, long frame,
                            double* out) {
  Impl& im = *impl_;
  Robot& r = im.robot(i);
  const long d = r.spec.dof;
  Impl::load_q(r, q);
  for (long c = 0; c < d; ++c) r.vv[c] = v[c];
  pinocchio::Data& data = im.work(r, tid).data;
  pinocchio::forwardKinematics(im.model(r), data, r.q_pin, r.vv, Vec::Zero(d));
  const Motion acc = pinocchio::getFrameClassicalAcceleration(
      im.model(r), data, static_cast<pinocchio::FrameIndex>(frame), pinocchio::LOCAL_WORLD_ALIGNED);
  const Eigen::Vector3d lin = r.base_R * acc.linear();
  const Eigen::Vector3d ang = r.base_R * acc.angular();
  for (int a = 0; a < 3; ++a) {
    out[a] = lin[a];
    out[3 + a] = ang[a];
  }
}

}  // namespace lagcons
