// Delays that vary in time, every edge's T_e(t) at once, as
// lagcons.network.delay_models.DelayTable evaluates them (the same formulas, the same
// order of operations): constants, sinusoids mean + amp sin(w t + phase), random paths
// mean + amp (u_k + (u_{k+1} - u_k) s^2 (3 - 2 s)) on knots u every correlation time, and
// user functions through a hook (Python, called once per stage).
#pragma once

#include <cmath>
#include <functional>
#include <stdexcept>
#include <vector>

namespace lagcons {

struct DelayTable {
  std::vector<double> values;  // T_e at the last time asked (constants kept as given)
  std::vector<long> sin_e;
  std::vector<double> sin_mean, sin_amp, sin_w, sin_phase;
  std::vector<long> rnd_e;
  std::vector<double> rnd_tc, rnd_mean, rnd_amp;
  std::vector<double> rnd_knots;  // (count of rnd_e, knots) row-major
  long rnd_count = 0;             // knots per path
  std::vector<long> fun_e;        // the slots a user function gives
  // the user functions' values at t, one per fun_e slot, into out
  std::function<void(double, double*)> functions;
  double at_t = NAN;

  bool empty() const { return values.empty(); }

  const double* at(double t) {
    if (t == at_t) return values.data();  // RK4's midpoint stages share their time
    for (size_t a = 0; a < sin_e.size(); ++a)
      values[static_cast<size_t>(sin_e[a])] = sin_mean[a] + sin_amp[a] * std::sin(sin_w[a] * t + sin_phase[a]);
    for (size_t a = 0; a < rnd_e.size(); ++a) {
      const double x = (t > 0.0 ? t : 0.0) / rnd_tc[a];
      const double kf = std::floor(x);
      const long k = static_cast<long>(kf);
      if (k + 1 >= rnd_count) throw std::runtime_error("random delay: the run outlasts its knots");
      const double s = x - kf;
      const double* u = rnd_knots.data() + static_cast<long>(a) * rnd_count;
      const double u0 = u[k], u1 = u[k + 1];
      values[static_cast<size_t>(rnd_e[a])] = rnd_mean[a] + rnd_amp[a] * (u0 + (u1 - u0) * (s * s * (3.0 - 2.0 * s)));
    }
    if (!fun_e.empty()) {
      std::vector<double> got(fun_e.size());
      functions(t, got.data());
      for (size_t a = 0; a < fun_e.size(); ++a) values[static_cast<size_t>(fun_e[a])] = got[a];
    }
    at_t = t;
    return values.data();
  }
};

}  // namespace lagcons
