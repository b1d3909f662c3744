// The network's coupling: e_i = sum_j w_ij(t) [y_i(t) - y_j(t - T_ij)] for every robot, as
// lagcons.loops.coupling.Coupling evaluates it. Each graph is CSR over the sources
// [y (n rows); delayed sources], k values a row: a delayed source p is y_{source[p]} at
// t - value[p] (constant delays, located once per distinct delay at each stage) or at
// t - T_slot[p](t) (delays that vary in time: slot[p] >= 0 in the DelayTable).
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "delays.hpp"
#include "history.hpp"

namespace lagcons {

struct Graph {
  std::vector<long> indptr, indices;  // n + 1, nnz
  std::vector<double> values;         // nnz
  std::vector<long> delayed;          // the delayed sources this graph reads, sorted
};

class Coupling {
 public:
  long n = 0, k = 0;
  std::vector<Graph> graphs;
  std::vector<double> delay_value;  // per delayed source [s], sorted by value
  std::vector<long> delay_source;   // its robot
  std::vector<long> delay_slot;     // its slot in `table` (-1: the constant delay_value)
  DelayTable table;                 // delays that vary in time
  std::vector<double> sources;      // (n + P) k: y, then the delayed sources

  void setup(long n_, long k_, std::vector<double> values, std::vector<long> robots) {
    n = n_;
    k = k_;
    if (values.size() != robots.size())
      throw std::invalid_argument("delays: values and sources differ in length");
    for (long j : robots)
      if (j < 0 || j >= n) throw std::invalid_argument("delays: source robot out of range");
    delay_value = std::move(values);
    delay_source = std::move(robots);
    delay_slot.assign(delay_value.size(), -1);
    sources.assign(static_cast<size_t>((n + static_cast<long>(delay_value.size())) * k), 0.0);
  }

  bool delayed() const { return !delay_value.empty(); }

  void add_graph(std::vector<long> indptr, std::vector<long> indices, std::vector<double> values) {
    if (static_cast<long>(indptr.size()) != n + 1)
      throw std::invalid_argument("graph: indptr must have n + 1 entries");
    if (indices.size() != values.size() || indptr.back() != static_cast<long>(indices.size()))
      throw std::invalid_argument("graph: indices and values must have indptr[n] entries");
    const long n_sources = n + static_cast<long>(delay_value.size());
    std::vector<bool> used(delay_value.size(), false);
    for (long c : indices) {
      if (c < 0 || c >= n_sources) throw std::invalid_argument("graph: column out of range");
      if (c >= n) used[static_cast<size_t>(c - n)] = true;
    }
    Graph g{std::move(indptr), std::move(indices), std::move(values), {}};
    for (size_t p = 0; p < used.size(); ++p)
      if (used[p]) g.delayed.push_back(static_cast<long>(p));
    graphs.push_back(std::move(g));
  }

  void check_graph(int graph) const {
    if (graph < 0 || graph >= static_cast<int>(graphs.size()))
      throw std::invalid_argument("graph index " + std::to_string(graph) + " not in [0, " +
                                  std::to_string(graphs.size()) + ")");
  }

  // e (n k) at time t with graph `graph`, the signals y (n k) already in sources[0, n k)
  void disagreement(double t, int graph, History& history, double* e) {
    const Graph& g = graphs[static_cast<size_t>(graph)];
    double* src = sources.data();
    History::Located at;
    double at_when = 0.0;
    bool located = false;
    const double* varying = table.empty() ? nullptr : table.at(t);
    for (long p : g.delayed) {
      const long slot = delay_slot[static_cast<size_t>(p)];
      const double when =
          slot < 0 ? t - delay_value[static_cast<size_t>(p)] : t - varying[slot];
      if (!located || when != at_when) {
        at = history.locate(when);
        at_when = when;
        located = true;
      }
      history.read(at, delay_source[static_cast<size_t>(p)] * k, k, src + (n + p) * k);
    }
    for (long i = 0; i < n; ++i) {
      double* out = e + i * k;
      for (long c = 0; c < k; ++c) out[c] = 0.0;
      for (long ent = g.indptr[i]; ent < g.indptr[i + 1]; ++ent) {
        const double w = g.values[ent];
        const double* row = src + g.indices[ent] * k;
        for (long c = 0; c < k; ++c) out[c] += w * row[c];
      }
    }
  }
};

}  // namespace lagcons
