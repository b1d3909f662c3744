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
//
// Leaders (lagcons.loops.leaders): L extra vertices n .. n + L - 1 that send the law's
// leader_signal of a prescribed motion. The caller evaluates the motions (Python: they may
// be any lagcons.motions.Motion) and hands in their states at the stage times, each a
// "leader state" of L x [q0, q0', q0''] (3 d values a leader): one per call of
// derivative/handle_events/push_history, three per RK4 step (t, t + h/2, t + h) for step
// and every interval of run. The leaders' signals are extra source rows of the coupling;
// the history keeps their rows and rates (leader_signal_rate) beside the robots'.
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
  long n_leaders = 0, leader_dim = 0;  // L leaders of d coordinates (set_leaders)
  long nv;                             // vertices: n + L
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

  // L leaders reading d coordinates, their state at t = 0 (the history before t = 0 is
  // their signal there); first of the network's settings (before set_delays)
  void set_leaders(long count, long dim, const double* at_zero);
  // values per leader state (L 3 d)
  long leader_width() const { return n_leaders * 3 * leader_dim; }
  // the leaders' state at the time of the next stage (copied), for the calls below
  void set_leader_state(const double* state);
  // the delay sources (value [s], vertex) and largest delay; then the graphs
  void set_delays(std::vector<double> values, std::vector<long> senders, double max_delay);
  // the history's y(0) (the robots' n k values; the leaders' signals at t = 0 appended)
  void start_history(const double* y0);
  // the leaders' signals at t = 0 (L k), what the history holds of them before t = 0
  const std::vector<double>& leader_y0() const { return leader_y0_; }

  // x' at time t with graph `graph` of the state x into dx; y, e, tau of that stage kept
  void derivative(const double* x, double t, int graph, double* dx);
  // one RK4 step of length h from (t, x) with k1 = f(t, x) given, into out; with leaders,
  // `leader` holds their states at t, t + h/2 and t + h
  void step(const double* x, const double* k1, double t, double h, int graph, double* out,
            const double* leader = nullptr);
  // the history sample at step boundary t after derivative(x, t) gave dx (and dx_left,
  // the old graph's, at a switch; null: the same)
  void push_history(double t, const double* dx, const double* dx_left);
  // the events lo .. hi - 1 at time t with graph `graph`, state x: messages leave (carrying
  // y(t)), arrive, then the controller samples
  void handle_events(const double* x, double t, int graph, long lo, long hi);
  // at t = 0: what every receiver of a sampled network holds first; no sample held yet
  void start_network(const double* y0);
  // run `count` intervals of the schedule in place on x (ev_lo/ev_hi: each interval's
  // events; with leaders, `leader` their 3 states per interval as in step); returns the
  // intervals done (it stops after a step that leaves |x| < 1e10), or -1 when interrupted
  // (x is then the state at the end of a finished step)
  long run(double* x, const double* a, const double* b, const long long* g, const long long* flags,
           const long long* ev_lo, const long long* ev_hi, long count, Record* rec,
           const double* leader = nullptr);
  // per robot, the values of each output: the law's, then 'received' (sampled
  // communication), then 'leader' (q0 of the first leader, with leaders)
  std::vector<long> output_widths() const;
  // the outputs of the last stage's robots (the law's from its state and e) into out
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
  void leader_signals(double* y) const;  // the leaders' y0 (L k) of the current state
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
  std::vector<double> leader_y0_, leader_call_;  // the leaders' y at t = 0; a state given
  const double* leader_now_ = nullptr;           // the leaders' state at the stage's time
};

}  // namespace lagcons
