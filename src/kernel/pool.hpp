// A pool of worker threads that claim work items (robots) one at a time.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define LAGCONS_PAUSE() _mm_pause()
#else
#define LAGCONS_PAUSE() ((void)0)
#endif

namespace lagcons {

// Worker threads that claim work items (robots) one at a time from an atomic ticket
// (epoch << 32 | next item). The calling thread claims items too and then waits only for
// the items already claimed: a worker the OS has not scheduled (another process holds the
// core) costs nothing, the caller does the stage alone. Which thread runs an item never
// changes what it computes (each item writes only its own outputs, each thread has its
// own Pinocchio Data), so any thread count gives bit-identical results.
class Pool {
 public:
  using Fn = void (*)(void* ctx, long item, int tid);

  explicit Pool(int workers) {
    for (int k = 0; k < workers; ++k) threads_.emplace_back([this, k] { work(k + 1); });
  }
  Pool(const Pool&) = delete;
  Pool& operator=(const Pool&) = delete;
  ~Pool() {
    stop_.store(true);
    {
      std::lock_guard<std::mutex> lock(mu_);
      cv_.notify_all();
    }
    for (auto& t : threads_) t.join();
  }

  // fn(ctx, item, tid) for item in [0, items), tid in [0, workers]; returns when all ran;
  // rethrows the first exception an item raised
  void run(long items, Fn fn, void* ctx) {
    const uint32_t e = epoch_.load(std::memory_order_relaxed) + 1;
    fn_.store(fn, std::memory_order_relaxed);
    ctx_.store(ctx, std::memory_order_relaxed);
    items_.store(items, std::memory_order_relaxed);
    done_.store(0, std::memory_order_relaxed);
    ticket_.store(static_cast<uint64_t>(e) << 32, std::memory_order_release);
    epoch_.store(e);  // seq_cst, paired with the sleepers' count (no lost wake-up)
    if (sleepers_.load() > 0) {
      std::lock_guard<std::mutex> lock(mu_);
      cv_.notify_all();
    }
    claim(e, 0);
    for (long spins = 0; done_.load(std::memory_order_acquire) < items; ++spins) {
      if (spins < 4096)
        LAGCONS_PAUSE();
      else
        std::this_thread::yield();  // a worker holding an item is not running
    }
    if (error_) {
      std::exception_ptr err = error_;
      error_ = nullptr;
      std::rethrow_exception(err);
    }
  }

 private:
  void claim(uint32_t e, int tid) {
    uint64_t t = ticket_.load(std::memory_order_acquire);
    for (;;) {
      if (static_cast<uint32_t>(t >> 32) != e) return;
      const long item = static_cast<long>(t & 0xffffffffu);
      if (item >= items_.load(std::memory_order_relaxed)) return;
      if (!ticket_.compare_exchange_weak(t, t + 1, std::memory_order_acq_rel,
                                         std::memory_order_acquire))
        continue;
      // epoch e cannot finish before this item is done: fn and ctx are still e's
      try {
        fn_.load(std::memory_order_relaxed)(ctx_.load(std::memory_order_relaxed), item, tid);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!error_) error_ = std::current_exception();
      }
      done_.fetch_add(1, std::memory_order_release);
      t = ticket_.load(std::memory_order_acquire);
    }
  }

  void work(int tid) {
    uint32_t seen = 0;
    while (!stop_.load()) {
      uint32_t e = epoch_.load();
      if (e != seen) {
        seen = e;
        claim(e, tid);
        continue;
      }
      // spin a little (stages follow each other within microseconds), then sleep
      auto t0 = std::chrono::steady_clock::now();
      bool changed = false;
      for (long spins = 0; !changed; ++spins) {
        LAGCONS_PAUSE();
        changed = epoch_.load(std::memory_order_relaxed) != seen || stop_.load();
        if ((spins & 63) == 63 &&
            std::chrono::steady_clock::now() - t0 > std::chrono::microseconds(200))
          break;
      }
      if (changed) continue;
      std::unique_lock<std::mutex> lock(mu_);
      sleepers_.fetch_add(1);
      cv_.wait(lock, [&] { return stop_.load() || epoch_.load() != seen; });
      sleepers_.fetch_sub(1);
    }
  }

  std::vector<std::thread> threads_;
  std::atomic<uint64_t> ticket_{0};
  std::atomic<long> done_{0};
  std::atomic<long> items_{0};
  std::atomic<Fn> fn_{nullptr};
  std::atomic<void*> ctx_{nullptr};
  std::atomic<uint32_t> epoch_{0};
  std::atomic<bool> stop_{false};
  std::atomic<int> sleepers_{0};
  std::mutex mu_;
  std::condition_variable cv_;
  std::exception_ptr error_;
};

}  // namespace lagcons
