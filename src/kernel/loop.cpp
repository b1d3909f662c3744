// The closed loop's numerics (loop.hpp): stages, RK4 steps, the history, runs of the schedule.
#include "loop.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace lagcons {

ClosedLoop::ClosedLoop(std::shared_ptr<FleetModel> fleet, std::shared_ptr<Law> law)
    : fleet_(std::move(fleet)), law_(std::move(law)) {
  n = fleet_->n;
  m = fleet_->m;
  k = law_->k;
  nm = n * m;
  size = 2 * nm + law_->n_state;
  for (auto* b : {&X_, &k1_, &k2_, &k3_, &k4_, &left_, &next_}) b->assign(static_cast<size_t>(size), 0.0);
  for (auto* b : {&tau_, &ext_}) b->assign(static_cast<size_t>(nm), 0.0);
  for (auto* b : {&y_, &e_, &held_e_, &sent_y_}) b->assign(static_cast<size_t>(n * k), 0.0);
  held_tau_.assign(static_cast<size_t>(nm), 0.0);
  held_rates_.assign(static_cast<size_t>(size - 2 * nm), 0.0);
  scratch_.assign(static_cast<size_t>(size), 0.0);
  coupling.setup(n, k, {}, {});
  history.width = n * k;
}

void ClosedLoop::set_threads(int slots) {
  fleet_->set_threads(slots, true);
  law_->set_threads(slots);
}

void ClosedLoop::set_delays(std::vector<double> values, std::vector<long> robots, double max_delay) {
  if (!coupling.graphs.empty()) throw std::logic_error("set_delays: call it before add_graph");
  coupling.setup(n, k, std::move(values), std::move(robots));
  history.max_delay = max_delay;
}

void ClosedLoop::evaluate(double t, int graph, double* dx) {
  const double* q = X_.data();
  const double* v = X_.data() + nm;
  const double* xc = X_.data() + 2 * nm;
  double* src = coupling.sources.data();
  for (long i = 0; i < n; ++i) law_->signal(i, q + i * m, v + i * m, xc, src + i * k);
  std::copy(src, src + n * k, y_.begin());
  held_stage_ = sampled_control && !sampling_;
  if (held_stage_) {  // a sampled-data controller between samples: its outputs are held
    if (!held_valid_) sample(t, graph);  // the first stage of a run: the sample at t = 0
    std::copy(held_tau_.begin(), held_tau_.end(), tau_.begin());
    std::copy(held_rates_.begin(), held_rates_.end(), dx + 2 * nm);
    std::copy(held_e_.begin(), held_e_.end(), e_.begin());
  } else if (messages.active()) {
    messages.disagreement(graph, src, e_.data());
  } else {
    coupling.disagreement(t, graph, history, e_.data());
  }
  if (external) external(t, q, v, ext_.data());
  stage_dx_ = dx;
  stage_t_ = t;
  // robots are independent here (each writes only its own rows of tau, dv and the
  // controller rates): any split across threads computes the same numbers
  fleet_->for_robots(
      [](void* self, long i, int tid) { static_cast<ClosedLoop*>(self)->robot_stage(i, tid); },
      this);
  std::copy(v, v + nm, dx);
}

void ClosedLoop::robot_stage(long i, int tid) {
  const double* qi = X_.data() + i * m;
  const double* vi = X_.data() + nm + i * m;
  const double* xc = X_.data() + 2 * nm;
  double* ti = tau_.data() + i * m;
  if (!held_stage_)
    law_->control(i, tid, stage_t_, qi, vi, xc, e_.data() + i * k, ti, stage_dx_ + 2 * nm);
  const long d = fleet_->dof[static_cast<size_t>(i)];
  double* dv = stage_dx_ + nm + i * m;
  if (external) {
    double* ei = ext_.data() + i * m;
    for (long c = 0; c < d; ++c) ei[c] = ti[c] + ei[c];  // tau + the external torque
    fleet_->forward_dynamics(i, tid, qi, vi, ei, dv);
  } else {
    fleet_->forward_dynamics(i, tid, qi, vi, ti, dv);
  }
  for (long c = d; c < m; ++c) dv[c] = 0.0;
}

void ClosedLoop::sample(double t, int graph) {
  // the controller at the state in X: e, tau and its state's rates, held until the next
  sampling_ = true;
  evaluate(t, graph, scratch_.data());
  sampling_ = false;
  held_stage_ = sampled_control;
  std::copy(tau_.begin(), tau_.end(), held_tau_.begin());
  std::copy(scratch_.begin() + 2 * nm, scratch_.end(), held_rates_.begin());
  std::copy(e_.begin(), e_.end(), held_e_.begin());
  held_valid_ = true;
}

void ClosedLoop::start_network(const double* y0) {
  if (messages.active()) messages.start(y0);
  held_valid_ = false;
}

void ClosedLoop::handle_events(const double* x, double t, int graph, long lo, long hi) {
  std::copy(x, x + size, X_.begin());
  bool signals = false;
  for (long ev = lo; ev < hi; ++ev) {
    const long kind = ev_kind[static_cast<size_t>(ev)];
    const long msg = ev_payload[static_cast<size_t>(ev)];
    if (kind == kSend) {
      if (!signals) {  // y(t) of every robot, once
        const double* q = X_.data();
        const double* v = X_.data() + nm;
        for (long i = 0; i < n; ++i)
          law_->signal(i, q + i * m, v + i * m, X_.data() + 2 * nm,
                       sent_y_.data() + i * k);
        signals = true;
      }
      messages.do_send(msg, sent_y_.data());
    } else if (kind == kArrive) {
      messages.do_arrive(msg);
    } else {
      sample(t, graph);
    }
  }
}

void ClosedLoop::derivative(const double* x, double t, int graph, double* dx) {
  coupling.check_graph(graph);
  std::copy(x, x + size, X_.begin());
  evaluate(t, graph, dx);
}

void ClosedLoop::step(const double* x, const double* k1, double t, double h, int graph,
                      double* out) {
  const double half = 0.5 * h;
  for (long c = 0; c < size; ++c) X_[c] = k1[c] * half + x[c];
  evaluate(t + half, graph, k2_.data());
  for (long c = 0; c < size; ++c) X_[c] = k2_[c] * half + x[c];
  evaluate(t + half, graph, k3_.data());
  for (long c = 0; c < size; ++c) X_[c] = k3_[c] * h + x[c];
  evaluate(t + h, graph, k4_.data());
  const double sixth = h / 6.0;
  for (long c = 0; c < size; ++c) {
    double acc = k2_[c] + k3_[c];
    acc = acc * 2.0;
    acc = acc + k1[c];
    acc = acc + k4_[c];
    out[c] = acc * sixth + x[c];
  }
}

void ClosedLoop::push_history(double t, const double* dx, const double* dx_left) {
  if (!coupling.delayed() || messages.active())
    throw std::logic_error("push_history: the loop keeps no history");
  const long W = n * k;
  double* rows = history.push(t);
  std::copy(y_.begin(), y_.end(), rows + W);
  const double* q = X_.data();
  const double* v = X_.data() + nm;
  const double* xc = X_.data() + 2 * nm;
  for (long i = 0; i < n; ++i)
    law_->signal_rate(i, q + i * m, v + i * m, xc, dx + nm + i * m, dx + 2 * nm,
                      rows + 2 * W + i * k);
  if (dx_left == nullptr) {
    std::copy(rows + 2 * W, rows + 3 * W, rows);
  } else {
    for (long i = 0; i < n; ++i)
      law_->signal_rate(i, q + i * m, v + i * m, xc, dx_left + nm + i * m, dx_left + 2 * nm,
                        rows + i * k);
  }
}

namespace {
struct OutputsJob {
  ClosedLoop* loop;
  Law* law;
  const double* X;
  const double* e;
  double* const* out;
  long m, nm, k;
};
}  // namespace

void ClosedLoop::outputs(double* const* out) {
  if (messages.active()) messages.received(out[law_->output_widths.size()]);
  if (law_->output_widths.empty()) return;
  OutputsJob job{this, law_.get(), X_.data(), e_.data(), out, m, nm, k};
  fleet_->for_robots(
      [](void* ctx, long i, int tid) {
        auto& j = *static_cast<OutputsJob*>(ctx);
        j.law->outputs(i, tid, j.X + i * j.m, j.X + j.nm + i * j.m, j.X + 2 * j.nm, j.e + i * j.k,
                       j.out);
      },
      &job);
}

void ClosedLoop::record(Record* rec, double t, int graph) {
  if (rec == nullptr || rec->k >= rec->capacity)
    throw std::runtime_error("the recorder is full (a bug: its capacity follows the schedule)");
  const long kk = rec->k;
  rec->t[kk] = t;
  std::copy(X_.begin(), X_.begin() + nm, rec->q + kk * nm);
  std::copy(X_.begin() + nm, X_.begin() + 2 * nm, rec->v + kk * nm);
  std::copy(tau_.begin(), tau_.end(), rec->tau + kk * nm);
  std::copy(y_.begin(), y_.end(), rec->y + kk * n * k);
  std::copy(X_.begin() + 2 * nm, X_.end(), rec->x + kk * (size - 2 * nm));
  rec->g[kk] = graph;
  if (!rec->outputs.empty()) {
    std::vector<double*> rows(rec->outputs.size());
    const size_t L = law_->output_widths.size();
    for (size_t o = 0; o < L; ++o) rows[o] = rec->outputs[o] + kk * n * law_->output_widths[o];
    if (rows.size() > L) rows[L] = rec->outputs[L] + kk * n * messages.max_in * k;
    outputs(rows.data());
  }
  rec->k = kk + 1;
}

long ClosedLoop::run(double* x, const double* a, const double* b, const long long* g,
                     const long long* flags, const long long* ev_lo, const long long* ev_hi,
                     long count, Record* rec) {
  const bool delayed = coupling.delayed() && !messages.active();
  long steps = 0;
  for (long idx = 0; idx < count; ++idx) {
    const double t0 = a[idx];
    const int graph = static_cast<int>(g[idx]);
    const long f = static_cast<long>(flags[idx]);
    coupling.check_graph(graph);
    std::copy(x, x + size, X_.begin());
    // the dynamics jump here (a switch, a message, a sample): with delays the history
    // needs the left derivative too, taken before the jump
    const bool switched = delayed && prev_graph_ >= 0 && (f & (kSwitch | kEvents));
    if (switched) evaluate(t0, static_cast<int>(prev_graph_), left_.data());
    if (f & kEvents) handle_events(x, t0, graph, static_cast<long>(ev_lo[idx]), static_cast<long>(ev_hi[idx]));
    evaluate(t0, graph, k1_.data());
    if (f & kRecord) record(rec, t0, graph);
    if (delayed) push_history(t0, k1_.data(), switched ? left_.data() : nullptr);
    step(x, k1_.data(), t0, b[idx] - t0, graph, next_.data());
    std::copy(next_.begin(), next_.end(), x);
    prev_graph_ = graph;
    if (f & kEnd) {
      for (long c = 0; c < size; ++c)
        if (!(x[c] > -1e10 && x[c] < 1e10)) return idx + 1;
      if (++steps % 16 == 0 && interrupted && interrupted()) return -1;
    }
  }
  return count;
}

}  // namespace lagcons
