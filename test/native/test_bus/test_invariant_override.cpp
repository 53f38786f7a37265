// support/invariant.h's handler can be replaced per translation unit: here
// it records instead of aborting, so the test can see it called with the
// condition's text.
#include <gtest/gtest.h>

#include <string>

namespace {
std::string g_failed;
int g_calls = 0;
void record(const char* expr) {
  g_failed = expr;
  ++g_calls;
}
}  // namespace

#define CBLA_INVARIANT_FAILED(expr, file, line) record(expr)
#include "support/invariant.h"

namespace {

TEST(Invariant, HandlerCanBeOverridden) {
  g_calls = 0;
  const int limit = 3;
  CBLA_INVARIANT(limit > 2);
  EXPECT_EQ(g_calls, 0);
  CBLA_INVARIANT(limit > 5);
  EXPECT_EQ(g_calls, 1);
  EXPECT_EQ(g_failed, "limit > 5");
}

}  // namespace
