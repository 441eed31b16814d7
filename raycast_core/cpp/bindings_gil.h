// bindings_gil.h - releases the GIL around the core's pure C++ work, and survives the interpreter's
// shutdown (binding layer; included by bindings.cpp before bindings_arrays.h and bindings_film.h).
//
// nb::gil_scoped_release takes the GIL back in its destructor with PyEval_RestoreThread. When a
// daemon Python thread comes back from a core call while the interpreter shuts down, Python 3.11
// ends that thread inside PyEval_RestoreThread with pthread_exit. pthread_exit unwinds the stack
// with a forced-unwind exception, and that cannot leave a (noexcept) destructor: std::terminate,
// and the whole process aborted ("terminate called without an active exception") instead of
// exiting normally. ReleaseGil catches that unwind and parks the thread until the process ends,
// which is what Python 3.14 itself does with such threads. It must not resume the unwind past
// this point: nanobind's dispatcher catches (...) without rethrowing, which glibc turns into an
// abort too. Nothing after the destructor runs in that thread, and the thread holds no GIL
// (CPython drops it before pthread_exit), so the main thread's shutdown goes on.
// The price, as in Python 3.14: code that joins such a thread after finalisation began (an
// embedding application's own thread, or one cancelled with pthread_cancel, whose unwind is
// caught the same way) now waits for ever instead of seeing the process abort. Neither CPython
// nor Blender joins them. Without libstdc++ (__GLIBCXX__ undefined: no abi::__forced_unwind to
// catch) the destructor only restores the GIL, as nb::gil_scoped_release's does, and the old
// abort remains.
#pragma once

#include <Python.h>

#include <chrono>
#include <thread>
#if defined(__GLIBCXX__)
#include <cxxabi.h>
#endif

namespace {

class ReleaseGil {
  public:
    ReleaseGil() : state_(PyEval_SaveThread()) {}
    ReleaseGil(const ReleaseGil &) = delete;
    ReleaseGil &operator=(const ReleaseGil &) = delete;
    ~ReleaseGil() {
#if defined(__GLIBCXX__)
        try {
            PyEval_RestoreThread(state_);
        } catch (abi::__forced_unwind &) {
            // The interpreter is finalising and ends this thread: park it instead, inside the
            // handler (leaving the handler without a rethrow would abort the process).
            for (;;) std::this_thread::sleep_for(std::chrono::hours(1));
        }
#else
        PyEval_RestoreThread(state_);
#endif
    }

  private:
    PyThreadState *state_;
};

}  // namespace
