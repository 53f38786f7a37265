// CBLA_INVARIANT(cond): a condition the code itself guarantees (not a check
// of an input: inputs are validated and dropped-and-counted). When it does
// not hold, the program is wrong, and carrying on would hide that:
//   - on the board (ARM, no operating system): a trap (HardFault; the
//     watchdog then restarts the board, which reports FAULT_WATCHDOG_RESET);
//   - on a host (tests, simulator, fuzzer): the condition, file and line on
//     stderr, then abort().
// Always on, in every build type (unlike assert()).
//
// Overridable: define CBLA_INVARIANT_FAILED(expr, file, line) before the
// first include of this header (or with -D), e.g. to log elsewhere. A
// handler that returns lets the code continue past the broken invariant;
// only tests should do that.
#pragma once

#ifndef CBLA_INVARIANT_FAILED
#if defined(__arm__) && !defined(__linux__)
#define CBLA_INVARIANT_FAILED(expr, file, line) __builtin_trap()
#else
#include <cstdio>
#include <cstdlib>
namespace cbla_support {
[[noreturn]] inline void invariant_failed(const char* expr, const char* file, int line) {
  std::fprintf(stderr, "%s:%d: invariant failed: %s\n", file, line, expr);
  std::abort();
}
}  // namespace cbla_support
#define CBLA_INVARIANT_FAILED(expr, file, line) ::cbla_support::invariant_failed(expr, file, line)
#endif
#endif

#define CBLA_INVARIANT(cond) ((cond) ? static_cast<void>(0) : CBLA_INVARIANT_FAILED(#cond, __FILE__, __LINE__))
// A branch the code never takes (a state no caller can create); `why` is a
// string literal.
#define CBLA_UNREACHABLE(why) CBLA_INVARIANT_FAILED("unreachable: " why, __FILE__, __LINE__)
