// support/invariant.h on a host: a broken invariant stops the program with
// the condition and where it is; a held one costs nothing visible. (The
// board's trap is exercised by nothing here: QEMU would just stop.)
#include <gtest/gtest.h>

#include "support/invariant.h"

namespace {

int checked_half(int even) {
  CBLA_INVARIANT(even % 2 == 0);
  return even / 2;
}

TEST(Invariant, HeldInvariantIsTransparent) { EXPECT_EQ(checked_half(8), 4); }

TEST(Invariant, BrokenInvariantAbortsWithConditionAndPlace) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH(checked_half(7), "test_invariant.cpp:[0-9]+: invariant failed: even % 2 == 0");
}

TEST(Invariant, UnreachableAbortsWithItsReason) {
  EXPECT_DEATH(CBLA_UNREACHABLE("no caller creates this state"), "invariant failed: .*no caller creates this state");
}

}  // namespace
