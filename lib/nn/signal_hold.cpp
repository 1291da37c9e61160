#include "nn/signal_hold.h"

#include <pthread.h>

#include <initializer_list>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace dn::nn {

namespace {
sigset_t make_held_set() noexcept {
  sigset_t set;
  sigfillset(&set);
  for (const int synchronous : {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGTRAP, SIGABRT, SIGSYS}) sigdelset(&set, synchronous);
  return set;
}
thread_local int hold_depth = 0;         // SignalHold scopes open on this thread
thread_local bool held_for_good = false;  // an OpenMP worker that hold_in_workers() reached

}  // namespace

const sigset_t& held_signals() noexcept {
  static const sigset_t set = make_held_set();
  return set;
}

SignalHold::SignalHold() noexcept {
  if (held_for_good) return;
  counted_ = true;
  if (hold_depth++ > 0) return;
  outermost_ = true;
  pthread_sigmask(SIG_BLOCK, &held_signals(), &saved_);
}

SignalHold::~SignalHold() {
  if (!counted_) return;
  --hold_depth;
  if (outermost_) pthread_sigmask(SIG_SETMASK, &saved_, nullptr);
}

void hold_in_workers() noexcept {
#ifdef _OPENMP
  // OpenMP keeps a pool of workers per calling thread and grows it when a larger team is asked for, so
  // the largest team held so far is remembered per thread.
  thread_local int held_team = 1;
  const int team = omp_get_max_threads();
  if (team <= held_team || omp_in_parallel()) return;
#pragma omp parallel num_threads(team)
  if (omp_get_thread_num() != 0 && !held_for_good) {
    pthread_sigmask(SIG_BLOCK, &held_signals(), nullptr);
    held_for_good = true;
  }
  held_team = team;
#endif
}

}  // namespace dn::nn
