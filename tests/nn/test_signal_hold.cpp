// Signals during matrix products: a handler must never run inside a oneDNN kernel (nn/signal_hold.h:
// Debian's oneDNN points rsp into the heap there, and a signal then corrupts it). Without the hold the
// storm below aborts in glibc's heap checks within a second, every try (measured before the fix).
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "doctest/doctest.h"
#include "nn/gemm.h"
#include "nn/signal_hold.h"
#include "nn/threads.h"

namespace {

std::atomic<long> handled{0};
void count_signal(int) { handled.fetch_add(1, std::memory_order_relaxed); }

// Installs count_signal for SIGUSR1 for the scope's lifetime.
struct CountingHandler {
  struct sigaction previous {};
  CountingHandler() {
    struct sigaction sa {};
    sa.sa_handler = count_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGUSR1, &sa, &previous);
  }
  ~CountingHandler() { sigaction(SIGUSR1, &previous, nullptr); }
};

}  // namespace

TEST_CASE("SignalHold: a signal raised in the scope is handled when the scope ends, on this thread") {
  const CountingHandler handler;
  const long before = handled.load();
  {
    const dn::nn::SignalHold hold;
    raise(SIGUSR1);  // thread-directed: pending while held
    CHECK(handled.load() == before);
    sigset_t pending;
    sigpending(&pending);
    CHECK(sigismember(&pending, SIGUSR1) == 1);
  }
  CHECK(handled.load() == before + 1);
  // Nested: the inner scope's end leaves them held; the outer one's delivers.
  {
    const dn::nn::SignalHold outer;
    {
      const dn::nn::SignalHold inner;
      raise(SIGUSR1);
    }
    CHECK(handled.load() == before + 1);
  }
  CHECK(handled.load() == before + 2);
  // The synchronous signals are never held (holding them would hang a faulting thread).
  CHECK(sigismember(&dn::nn::held_signals(), SIGSEGV) == 0);
  CHECK(sigismember(&dn::nn::held_signals(), SIGABRT) == 0);
  CHECK(sigismember(&dn::nn::held_signals(), SIGTERM) == 1);
  CHECK(sigismember(&dn::nn::held_signals(), SIGINT) == 1);
}

TEST_CASE("gemm: products stay exact and the heap intact under a storm of process-directed signals") {
  const CountingHandler handler;
  for (const int threads : {1, 2}) {
    CAPTURE(threads);
    const long before = handled.load();
    bool exact = true;
    int products = 0;
    {
      // Only the computing thread and its OpenMP workers take the signals: this thread holds them while
      // it waits, and so does the storm's.
      const dn::nn::SignalHold waiting;
      std::atomic<bool> done{false};
      std::thread compute([&] {
        pthread_sigmask(SIG_UNBLOCK, &dn::nn::held_signals(), nullptr);  // it was born holding them
        dn::nn::set_num_threads(threads);
        // A fresh thread has a fresh OpenMP pool: made here, outside any product, its workers take
        // signals, as the trainer's conv loops leave them.
        int team = 0;
#pragma omp parallel
        {
#pragma omp atomic
          ++team;
        }
        CHECK(team == threads);
        // 256^3 products run oneDNN's JIT kernels and, with 2 threads, its own team.
        const int n = 256;
        std::vector<float> a(n * n, 0.5f), b(n * n, 0.25f), c(n * n);
        const auto start = std::chrono::steady_clock::now();
        while (std::chrono::steady_clock::now() - start < std::chrono::milliseconds(1500)) {
          std::vector<float> churn(1000 + products % 7 * 100, 1.0f);  // heap traffic beside the kernels
          dn::nn::gemm(false, products % 2 == 1, n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n);
          exact = exact && c[0] == 0.125f * n && c[n * n - 1] == 0.125f * n && churn[999] == 1.0f;
          ++products;
        }
        done = true;
      });
      std::thread storm([&] {
        pthread_sigmask(SIG_BLOCK, &dn::nn::held_signals(), nullptr);
        while (!done.load()) {
          kill(getpid(), SIGUSR1);
          usleep(50);
        }
      });
      compute.join();
      storm.join();
    }
    CHECK(exact);
    CHECK(products > 10);
    CHECK(handled.load() - before > 100);  // the signals were delivered, between products
  }
}
