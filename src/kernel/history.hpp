// The Hermite history of the sent signal y (n robots x k values), as
// lagcons.loops.history.SignalHistory keeps it: at every step boundary t_k the rows
// [y'(t_k-), y(t_k), y'(t_k+)]; samples older than the largest delay (plus one interval)
// are dropped. Pure numerics: the signal before t = 0 comes from a hook.
#pragma once

#include <algorithm>
#include <functional>
#include <stdexcept>
#include <vector>

namespace lagcons {

class History {
 public:
  long width = 0;          // n k values per row
  double max_delay = 0.0;  // the largest delay queried [s]
  // y(t) for t < 0 into out (width values); empty: the constant y(0)
  std::function<void(double, double*)> before_zero;

  // Where y(when) comes from: a row of `width` values (before the first sample, or a
  // single sample), or the Hermite weights on the interval that holds `when`.
  struct Located {
    const double* row = nullptr;  // y of every robot, or null: Hermite from r0
    const double* r0 = nullptr;   // rows y_k, d_right_k, d_left_{k+1}, y_{k+1}, width apart
    double w0 = 0, w1 = 0, w2 = 0, w3 = 0;
  };

  void start(const double* y0) {
    y0_.assign(y0, y0 + width);
    times_.clear();
    rows_.clear();
    base_ = 0;
    before_cached_ = false;
  }

  size_t count() const { return times_.size() - base_; }
  long bytes() const { return static_cast<long>(8 * (rows_.capacity() + times_.capacity())); }

  // Append the sample at t (times increase); returns its rows (d_left, y, d_right).
  double* push(double t) {
    // drop what no query can reach: keep the last sample at or before t - max_delay
    const double horizon = t - max_delay;
    while (count() >= 2 && times_[base_ + 1] <= horizon) ++base_;
    if (base_ > 64 && base_ * 2 > times_.size()) {
      times_.erase(times_.begin(), times_.begin() + static_cast<long>(base_));
      rows_.erase(rows_.begin(), rows_.begin() + static_cast<long>(base_ * 3 * width));
      base_ = 0;
    }
    times_.push_back(t);
    rows_.resize(rows_.size() + static_cast<size_t>(3 * width));
    return rows_.data() + (times_.size() - 1) * 3 * width;
  }

  Located locate(double when) {
    Located at;
    const size_t n_samples = count();
    if (n_samples == 0 || when < times_[base_]) {
      at.row = y0_.data();
      if (before_zero) {
        if (!before_cached_ || before_at_ != when) {
          before_row_.resize(static_cast<size_t>(width));
          before_zero(when, before_row_.data());
          before_at_ = when;
          before_cached_ = true;
        }
        at.row = before_row_.data();
      }
      return at;
    }
    const double* rows = rows_.data();
    if (n_samples == 1) {
      at.row = rows + base_ * 3 * width + width;
      return at;
    }
    // k: the last sample at or before `when`, at most count - 2 (as bisect_right - 1)
    auto first = times_.begin() + static_cast<long>(base_);
    size_t k = static_cast<size_t>(std::upper_bound(first, times_.end(), when) - first);
    k = k == 0 ? 0 : k - 1;
    if (k > n_samples - 2) k = n_samples - 2;
    const double t0 = *(first + static_cast<long>(k));
    const double hh = *(first + static_cast<long>(k) + 1) - t0;
    const double sx = (when - t0) / hh;
    const double s2 = sx * sx;
    const double s3 = s2 * sx;
    at.w0 = 2 * s3 - 3 * s2 + 1;
    at.w1 = (s3 - 2 * s2 + sx) * hh;
    at.w2 = (s3 - s2) * hh;
    at.w3 = -2 * s3 + 3 * s2;
    at.r0 = rows + (base_ + k) * 3 * width + width;
    return at;
  }

  // values [from, from + count) of the located row into out
  void read(const Located& at, long from, long count_, double* out) const {
    if (at.row != nullptr) {
      std::copy(at.row + from, at.row + from + count_, out);
      return;
    }
    const double* r0 = at.r0 + from;
    for (long c = 0; c < count_; ++c) {
      double acc = at.w0 * r0[c];
      acc = acc + at.w1 * r0[width + c];
      acc = acc + at.w2 * r0[2 * width + c];
      acc = acc + at.w3 * r0[3 * width + c];
      out[c] = acc;
    }
  }

 private:
  std::vector<double> times_;  // sample k is times_[k - base_] ... kept from index base_
  std::vector<double> rows_;   // 3 width per sample
  size_t base_ = 0;            // first live sample
  std::vector<double> y0_;     // y(0): the history before t = 0 without a hook
  std::vector<double> before_row_;
  double before_at_ = 0.0;
  bool before_cached_ = false;
};

}  // namespace lagcons
