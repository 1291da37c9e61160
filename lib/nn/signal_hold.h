// Holds the asynchronous signals (SIGINT, SIGTERM, SIGUSR1, SIGALRM, SIGPROF, ...) of the calling thread
// for the scope's lifetime; held signals stay pending and their handlers run when the scope ends, on the
// thread's own stack. The synchronous ones (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGTRAP, SIGABRT, SIGSYS)
// are never held.
//
// Why: Debian 12's oneDNN (2.6) runs its JIT sgemm kernels with rsp pointing into a heap workspace, so a
// signal handler that runs on a thread inside one pushes its frame into the heap. A SIGTERM to a
// `denoise train` (whose handler only sets a flag) aborted the process in glibc's heap checks about one
// time in five, and a signal every 50 us did so within a second (oneDNN issue 4845; upstream fixed it in
// PR 4855, 2026, after the version Debian 12 ships). gemm() holds the signals around each oneDNN call,
// and hold_in_workers() holds them for good in the OpenMP workers that oneDNN's own team may use. Loops
// that issue many products (the conv chunks) hold once around the loop: a hold costs two system calls
// (~3 us measured on a loaded 2-core EPYC), and nested holds, or holds on a worker held for good, cost
// nothing.
#pragma once

#include <signal.h>

namespace dn::nn {

class SignalHold {
 public:
  SignalHold() noexcept;
  ~SignalHold();
  SignalHold(const SignalHold&) = delete;
  SignalHold& operator=(const SignalHold&) = delete;

 private:
  sigset_t saved_;
  bool counted_ = false;    // this scope is counted in the thread's depth
  bool outermost_ = false;  // this scope set the mask and restores it
};

// The set of signals SignalHold holds.
const sigset_t& held_signals() noexcept;

// Holds those signals, for good, in the OpenMP worker threads of the calling thread's team of
// omp_get_max_threads() threads (not in the calling thread). Runs one parallel region the first time a
// thread asks for a team of that size, then returns at once: process-directed signals then go to a thread
// outside oneDNN's kernels, or wait for the caller's SignalHold to end.
void hold_in_workers() noexcept;

}  // namespace dn::nn
