// Python bindings of the laws (Gain, the shipped laws' constructors) and of the closed loop
// (its network, the hooks that call Python, stages, steps and runs of the schedule).
#pragma once

#include "bind_util.hpp"

namespace lagcons {

inline void bind_loop(py::module_& mod) {
  using namespace bind;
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
          "set_delay_table",
          [](ClosedLoop& c, std::vector<double> constant, std::vector<long> slots,
             std::vector<long> sin_e, std::vector<double> sin_mean, std::vector<double> sin_amp,
             std::vector<double> sin_w, std::vector<double> sin_phase, std::vector<long> rnd_e,
             std::vector<double> rnd_tc, std::vector<double> rnd_mean,
             std::vector<double> rnd_amp, const In& rnd_knots, std::vector<long> fun_e,
             py::object functions) {
            if (slots.size() != c.coupling.delay_value.size())
              throw std::invalid_argument("set_delay_table: one slot per delayed source");
            DelayTable& d = c.coupling.table;
            d.values = std::move(constant);
            const long E = static_cast<long>(d.values.size());
            for (long sl : slots)
              if (sl < -1 || sl >= E) throw std::invalid_argument("set_delay_table: bad slot");
            c.coupling.delay_slot = std::move(slots);
            d.sin_e = std::move(sin_e), d.sin_mean = std::move(sin_mean);
            d.sin_amp = std::move(sin_amp), d.sin_w = std::move(sin_w);
            d.sin_phase = std::move(sin_phase);
            d.rnd_e = std::move(rnd_e), d.rnd_tc = std::move(rnd_tc);
            d.rnd_mean = std::move(rnd_mean), d.rnd_amp = std::move(rnd_amp);
            d.rnd_count = d.rnd_e.empty() ? 0 : static_cast<long>(rnd_knots.size()) / static_cast<long>(d.rnd_e.size());
            d.rnd_knots.assign(rnd_knots.data(), rnd_knots.data() + rnd_knots.size());
            d.fun_e = std::move(fun_e);
            for (const auto* v : {&d.sin_e, &d.rnd_e, &d.fun_e})
              for (long e : *v)
                if (e < 0 || e >= E) throw std::invalid_argument("set_delay_table: bad edge");
            const size_t nf = d.fun_e.size();
            d.functions = nullptr;
            if (nf) {
              d.functions = [functions, nf](double t, double* out) {
                py::gil_scoped_acquire acquire;
                In got = functions(t).cast<In>();
                const double* p = in_ptr(got, static_cast<py::ssize_t>(nf), "delay functions");
                std::copy(p, p + nf, out);
              };
            }
            d.at_t = NAN;
          },
          py::arg("constant"), py::arg("slots"), py::arg("sin_e"), py::arg("sin_mean"),
          py::arg("sin_amp"), py::arg("sin_w"), py::arg("sin_phase"), py::arg("rnd_e"),
          py::arg("rnd_tc"), py::arg("rnd_mean"), py::arg("rnd_amp"), py::arg("rnd_knots"),
          py::arg("fun_e"), py::arg("functions"),
          "delays that vary in time: the table of the edges (DelayTable.spec) and each "
          "delayed source's slot in it (-1: its constant delay)")
      .def(
          "set_messages",
          [](ClosedLoop& c, std::vector<long> edge_receiver, std::vector<long> edge_sender,
             std::vector<long> edge, std::vector<long> source, std::vector<double> send,
             std::vector<bool> lost, py::list graphs) {
            Messages& mg = c.messages;
            mg.n = c.n, mg.k = c.k, mg.E = static_cast<long>(edge_sender.size());
            if (edge_receiver.size() != edge_sender.size() || edge.size() != source.size() ||
                send.size() != edge.size() || lost.size() != edge.size())
              throw std::invalid_argument("set_messages: arrays of mismatched lengths");
            for (size_t a = 0; a < edge.size(); ++a)
              if (edge[a] < 0 || edge[a] >= mg.E || source[a] < 0 || source[a] >= c.n)
                throw std::invalid_argument("set_messages: a message's edge or source is out of range");
            mg.edge_receiver = std::move(edge_receiver), mg.edge_sender = std::move(edge_sender);
            mg.edge = std::move(edge), mg.source = std::move(source), mg.send = std::move(send);
            mg.lost.assign(lost.begin(), lost.end());
            mg.graphs.clear();
            for (auto item : graphs) {
              auto g = item.cast<py::tuple>();
              Messages::Graph gr{g[0].cast<std::vector<long>>(), g[1].cast<std::vector<long>>(),
                                 g[2].cast<std::vector<double>>(), g[3].cast<std::vector<double>>()};
              if (static_cast<long>(gr.indptr.size()) != c.n + 1 ||
                  static_cast<long>(gr.degree.size()) != c.n)
                throw std::invalid_argument("set_messages: a graph has the wrong size");
              for (long e : gr.indices)
                if (e < 0 || e >= mg.E) throw std::invalid_argument("set_messages: bad edge index");
              mg.graphs.push_back(std::move(gr));
            }
            if (mg.graphs.size() != c.coupling.graphs.size())
              throw std::invalid_argument("set_messages: one CSR per graph");
            mg.setup_out();
          },
          py::arg("edge_receiver"), py::arg("edge_sender"), py::arg("edge"), py::arg("source"),
          py::arg("send"), py::arg("lost"), py::arg("graphs"),
          "sampled communication: the union graph's edges, every message (edge, sender, send "
          "time, lost) and per graph (indptr, indices over the edges, weights, degrees)")
      .def_property_readonly("received_width",
                             [](const ClosedLoop& c) { return c.messages.max_in; })
      .def(
          "set_events",
          [](ClosedLoop& c, std::vector<long> kinds, std::vector<long> payload) {
            if (kinds.size() != payload.size())
              throw std::invalid_argument("set_events: kinds and payload differ in length");
            for (size_t a = 0; a < kinds.size(); ++a) {
              if (kinds[a] < 0 || kinds[a] > 2) throw std::invalid_argument("set_events: bad kind");
              if (kinds[a] != kSample && (payload[a] < 0 || payload[a] >= static_cast<long>(c.messages.edge.size())))
                throw std::invalid_argument("set_events: a message index is out of range");
            }
            c.ev_kind = std::move(kinds);
            c.ev_payload = std::move(payload);
          },
          py::arg("kinds"), py::arg("payload"))
      .def_readwrite("sampled_control", &ClosedLoop::sampled_control)
      .def(
          "start_network",
          [](ClosedLoop& c, const In& y0) {
            c.start_network(in_ptr(y0, c.n * c.k, "y0"));
          },
          py::arg("y0"))
      .def(
          "handle_events",
          [](ClosedLoop& c, const In& x, double t, int graph, long lo, long hi) {
            c.coupling.check_graph(graph);
            if (lo < 0 || hi < lo || hi > static_cast<long>(c.ev_kind.size()))
              throw std::invalid_argument("handle_events: lo, hi out of range");
            const double* px = in_ptr(x, c.size, "x");
            py::gil_scoped_release release;
            c.handle_events(px, t, graph, lo, hi);
          },
          py::arg("x"), py::arg("t"), py::arg("graph"), py::arg("lo"), py::arg("hi"))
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
            std::vector<long> widths = c.law()->output_widths;
            if (c.messages.active()) widths.push_back(c.messages.max_in * c.k);  // 'received'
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
             const InInt& flags, const InInt& ev_lo, const InInt& ev_hi,
             std::shared_ptr<RecordArrays> record) {
            const py::ssize_t count = a.size();
            double* px = out_ptr(x, c.size, "x");
            const double *pa = in_ptr(a, count, "a"), *pb = in_ptr(b, count, "b");
            if (g.size() != count || flags.size() != count || ev_lo.size() != count ||
                ev_hi.size() != count)
              throw std::invalid_argument(
                  "run: a, b, g, flags, ev_lo and ev_hi must have one entry per interval");
            const long long *pg = g.data(), *pf = flags.data();
            const long long *plo = ev_lo.data(), *phi = ev_hi.data();
            const long long n_events = static_cast<long long>(c.ev_kind.size());
            for (py::ssize_t idx = 0; idx < count; ++idx)
              if ((pf[idx] & kEvents) && (plo[idx] < 0 || phi[idx] < plo[idx] || phi[idx] > n_events))
                throw std::invalid_argument("run: an interval's events are out of range");
            c.interrupted = [] {
              py::gil_scoped_acquire acquire;
              return PyErr_CheckSignals() != 0;
            };
            long done;
            {
              py::gil_scoped_release release;
              done = c.run(px, pa, pb, pg, pf, plo, phi, static_cast<long>(count),
                           record ? &record->rec : nullptr);
            }
            c.interrupted = nullptr;
            if (done < 0) throw py::error_already_set();  // the signal handler's exception
            return py::make_tuple(done, record ? record->rec.k : 0);
          },
          py::arg("x"), py::arg("a"), py::arg("b"), py::arg("g"), py::arg("flags"),
          py::arg("ev_lo"), py::arg("ev_hi"), py::arg("record") = nullptr,
          "run the schedule's intervals in place on x: (intervals done, the recorder's next "
          "sample)");
}

}  // namespace lagcons
