// Sampled communication in the kernel, as lagcons.loops.messages.Messages keeps it: every
// message captures its sender's signal when it is sent; on arrival it replaces the value
// its edge holds unless it is lost or older than what is held; e_i = sum_j w_ij [y_i -
// held_ij] over the active graph's edges (CSR over the union graph's edges).
#pragma once

#include <limits>
#include <stdexcept>
#include <vector>

namespace lagcons {

struct Messages {
  long n = 0, k = 0, E = 0;  // robots, signal size, edges of the union graph
  std::vector<long> edge_sender, edge_receiver;  // per union edge (j, i)
  std::vector<long> edge, source;                // per message
  std::vector<double> send;                      // per message [s]
  std::vector<char> lost;                        // per message
  std::vector<double> values;                    // (messages, k)
  std::vector<double> held;                      // (E, k)
  std::vector<double> held_send;                 // (E)
  struct Graph {
    std::vector<long> indptr, indices;  // n + 1, over union edges
    std::vector<double> weights, degree;
  };
  std::vector<Graph> graphs;
  // the 'received' output: union edge -> (robot i, its slot among i's in-neighbours)
  std::vector<long> out_slot;
  long max_in = 1;

  bool active() const { return E > 0 || !edge.empty(); }

  void setup_out() {
    std::vector<long> count(static_cast<size_t>(n), 0);
    out_slot.assign(static_cast<size_t>(E), 0);
    max_in = 1;
    for (long e = 0; e < E; ++e) {
      const long i = edge_receiver[static_cast<size_t>(e)];
      out_slot[static_cast<size_t>(e)] = count[static_cast<size_t>(i)]++;
      if (count[static_cast<size_t>(i)] > max_in) max_in = count[static_cast<size_t>(i)];
    }
  }

  void start(const double* y0) {
    held.assign(static_cast<size_t>(E * k), 0.0);
    for (long e = 0; e < E; ++e)
      for (long c = 0; c < k; ++c) held[e * k + c] = y0[edge_sender[static_cast<size_t>(e)] * k + c];
    held_send.assign(static_cast<size_t>(E), -std::numeric_limits<double>::infinity());
    values.assign(edge.size() * static_cast<size_t>(k), 0.0);
  }

  void do_send(long m, const double* y) {
    const long j = source[static_cast<size_t>(m)];
    for (long c = 0; c < k; ++c) values[m * k + c] = y[j * k + c];
  }

  void do_arrive(long m) {
    const long e = edge[static_cast<size_t>(m)];
    if (lost[static_cast<size_t>(m)] || !(send[static_cast<size_t>(m)] > held_send[static_cast<size_t>(e)]))
      return;
    for (long c = 0; c < k; ++c) held[e * k + c] = values[m * k + c];
    held_send[static_cast<size_t>(e)] = send[static_cast<size_t>(m)];
  }

  void disagreement(int graph, const double* y, double* e_out) const {
    const Graph& g = graphs[static_cast<size_t>(graph)];
    std::vector<double> acc(static_cast<size_t>(k));
    for (long i = 0; i < n; ++i) {
      // deg_i y_i - sum_e w_e held_e, the sum first (as numpy's sparse product)
      for (long c = 0; c < k; ++c) acc[static_cast<size_t>(c)] = 0.0;
      for (long ent = g.indptr[i]; ent < g.indptr[i + 1]; ++ent) {
        const double w = g.weights[static_cast<size_t>(ent)];
        const double* h = held.data() + g.indices[static_cast<size_t>(ent)] * k;
        for (long c = 0; c < k; ++c) acc[static_cast<size_t>(c)] += w * h[c];
      }
      double* out = e_out + i * k;
      for (long c = 0; c < k; ++c)
        out[c] = g.degree[static_cast<size_t>(i)] * y[i * k + c] - acc[static_cast<size_t>(c)];
    }
  }

  // (n, max_in, k): what each robot holds from its in-neighbours (0 where it has fewer)
  void received(double* out) const {
    for (long a = 0; a < n * max_in * k; ++a) out[a] = 0.0;
    for (long e = 0; e < E; ++e) {
      const long i = edge_receiver[static_cast<size_t>(e)];
      double* row = out + (i * max_in + out_slot[static_cast<size_t>(e)]) * k;
      for (long c = 0; c < k; ++c) row[c] = held[e * k + c];
    }
  }
};

}  // namespace lagcons
