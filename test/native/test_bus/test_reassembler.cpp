// What bus::Reassembler makes of frames is stated once for the C++ and the
// host reassembler in proto/vectors/rx/*.rxvec (test_bus_vectors runs them);
// here only what those cannot express: API misuse and configuration checks.
#include <gtest/gtest.h>

#include "bus/transfer.h"
#include "bus_test_util.h"

using bus_test::frames_of;
using bus_test::id_of;
using bus_test::pattern;

TEST(Reassembler, NoPlaceForTheResultIsCountedAsMalformed) {
  bus::RxSlot slots[2];
  bus::Reassembler rx;
  ASSERT_TRUE(rx.init(slots, 2, bus::RxConfig{}));
  const auto fs = frames_of(id_of(bus::Kind::kHeartbeat, 3), 1, pattern(30, 1));
  EXPECT_FALSE(rx.push(fs[0], 1, nullptr));
  EXPECT_EQ(rx.counters().malformed, 1u);
  EXPECT_EQ(rx.counters().frames, 1u);
  // Nothing was started: the rest of the transfer finds no start frame.
  bus::RxTransfer t;
  EXPECT_FALSE(rx.push(fs[1], 1, &t));
  EXPECT_EQ(rx.counters().missing_start, 1u);
}

TEST(Reassembler, InitRejectsBadConfiguration) {
  bus::RxSlot slots[1];
  bus::Reassembler r;
  bus::RxConfig cfg;
  EXPECT_FALSE(r.init(nullptr, 1, cfg));
  EXPECT_FALSE(r.init(slots, 0, cfg));
  cfg.timeout_ms = 0;
  EXPECT_FALSE(r.init(slots, 1, cfg));
  cfg.timeout_ms = 100;
  cfg.local_node_id = 128;
  EXPECT_FALSE(r.init(slots, 1, cfg));
  cfg.local_node_id = 127;
  EXPECT_TRUE(r.init(slots, 1, cfg));
}
