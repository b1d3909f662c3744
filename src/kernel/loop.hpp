// The closed loop of a law on a fleet and a network, in whole RK4 steps (pure numerics:
// Python reaches it through bindings.cpp, its callables through the hooks below).
//
// The state is x = [q (n m), v (n m), the law's controller block] as in
// lagcons.loops.protocol.StateLayout. A stage: every robot's signal y_i; the
// disagreement e over the active graph (coupling.hpp, delayed signals from the history);
// then per robot, across the fleet's thread pool, the law's tau_i and state rate and the
// plant's forward dynamics under tau_i + the external torque. run() executes a chunk of
// the step schedule of lagcons.sim.schedule (intervals with flags), as the Python loop of
// lagcons.sim.integrator does.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "coupling.hpp"
#include "fleet.hpp"
#include "history.hpp"
#include "laws.hpp"
#include "messages.hpp"

namespace lagcons {

// the schedule's interval flags (lagcons.sim.schedule) and the events' kinds
// (lagcons.loops.messages)
constexpr long kStart = 1, kEnd = 2, kRecord = 4, kSwitch = 8, kEvents = 16;
constexpr long kSend = 0, kArrive = 1, kSample = 2;

// where run() records samples (the simulator's Recorder arrays)
struct Record {
  double *t = nullptr, *q = nullptr, *v = nullptr, *tau = nullptr, *y = nullptr, *x = nullptr;
  long long* g = nullptr;
  std::vector<double*> outputs;  // one per law output, (capacity, n, width)
  long capacity = 0;
  long k = 0;  // the next sample
};

class ClosedLoop {
 public:
  ClosedLoop(std::shared_ptr<FleetModel> fleet, std::shared_ptr<Law> law);

  long n, m, k, nm, size;
  Coupling coupling;
  History history;
  Messages messages;          // sampled communication (messages.active())
  bool sampled_control = false;  // a sampled-data controller: tau, rates, e held
  std::vector<long> ev_kind, ev_payload;  // the run's events, sorted
  // the external torque of every robot at time t into out (n m), or empty
  std::function<void(double, const double*, const double*, double*)> external;
  // true when the run must stop (a signal arrived); checked every 16 steps
  std::function<bool()> interrupted;

  void set_threads(int slots);
  int threads() const { return fleet_->threads(); }

  // the delay sources (value [s], robot) and largest delay; then the graphs
  void set_delays(std::vector<double> values, std::vector<long> robots, double max_delay);

  // x' at time t with graph `graph` of the state x into dx; y, e, tau of that stage kept
  void derivative(const double* x, double t, int graph, double* dx);
  // one RK4 step of length h from (t, x) with k1 = f(t, x) given, into out
  void step(const double* x, const double* k1, double t, double h, int graph, double* out);
  // the history sample at step boundary t after derivative(x, t) gave dx (and dx_left,
  // the old graph's, at a switch; null: the same)
  void push_history(double t, const double* dx, const double* dx_left);
  // the events lo .. hi - 1 at time t with graph `graph`, state x: messages leave (carrying
  // y(t)), arrive, then the controller samples
  void handle_events(const double* x, double t, int graph, long lo, long hi);
  // at t = 0: what every receiver of a sampled network holds first; no sample held yet
  void start_network(const double* y0);
  // run `count` intervals of the schedule in place on x (ev_lo/ev_hi: each interval's
  // events); returns the intervals done (it stops after a step that leaves |x| < 1e10), or
  // -1 when interrupted (x is then the state at the end of a finished step)
  long run(double* x, const double* a, const double* b, const long long* g, const long long* flags,
           const long long* ev_lo, const long long* ev_hi, long count, Record* rec);
  // the law's outputs of the last stage's robots (its state and e) into out
  void outputs(double* const* out);
  void restart() {
    prev_graph_ = -1;
    held_valid_ = false;
  }

  const std::vector<double>& y() const { return y_; }
  const std::vector<double>& e() const { return e_; }
  const std::vector<double>& tau() const { return tau_; }
  const std::shared_ptr<Law>& law() const { return law_; }

 private:
  void evaluate(double t, int graph, double* dx);
  void robot_stage(long i, int tid);
  void sample(double t, int graph);
  void record(Record* rec, double t, int graph);

  std::shared_ptr<FleetModel> fleet_;
  std::shared_ptr<Law> law_;
  std::vector<double> X_, y_, e_, tau_, ext_, k1_, k2_, k3_, k4_, left_, next_;
  double* stage_dx_ = nullptr;
  double stage_t_ = 0.0;
  long prev_graph_ = -1;
  bool sampling_ = false, held_valid_ = false, held_stage_ = false;
  std::vector<double> held_tau_, held_rates_, held_e_, scratch_, sent_y_;
};

}  // namespace lagcons
