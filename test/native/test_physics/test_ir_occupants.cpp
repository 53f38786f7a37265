#include <gtest/gtest.h>

#include <vector>

#include "physics/ir_model.h"
#include "physics/occupants.h"
#include "stats.h"

using namespace cbla::physics;
using physics_test::stats_of;

namespace {

OccupantPath standing(float x, float y, float enter, float leave) {
  OccupantPath p;
  p.enter_s = enter;
  p.leave_s = leave;
  p.waypoints.push_back(Waypoint{enter, x, y});
  return p;
}

// Mean IR reading over n steps of 0.05 s from t0 (updating t in place).
float mean_reading(IrModel& ir, const Occupants& room, float& t, int n) {
  std::vector<uint16_t> r;
  for (int i = 0; i < n; ++i) {
    t += 0.05f;
    ir.update(t, 0.05f, &room);
    r.push_back(ir.read_counts());
  }
  return stats_of(r).mean;
}

}  // namespace

TEST(Occupants, PathInterpolatesAndRespectsEnterLeave) {
  OccupantPath p;
  p.enter_s = 1.0f;
  p.leave_s = 9.0f;
  p.waypoints = {Waypoint{2.0f, 0.0f, 0.0f}, Waypoint{4.0f, 2.0f, 0.0f}, Waypoint{8.0f, 2.0f, 4.0f}};
  ASSERT_EQ(p.validate(), nullptr);
  EXPECT_FALSE(p.present(0.5f));
  EXPECT_TRUE(p.present(1.0f));
  EXPECT_FALSE(p.present(9.0f));
  EXPECT_FLOAT_EQ(p.position(1.5f).x_m, 0.0f);  // waits at the first waypoint
  EXPECT_FLOAT_EQ(p.position(3.0f).x_m, 1.0f);
  EXPECT_FLOAT_EQ(p.position(6.0f).y_m, 2.0f);
  EXPECT_FLOAT_EQ(p.position(8.5f).y_m, 4.0f);  // stays at the last one

  Occupants room;
  ASSERT_EQ(room.add(p), nullptr);
  EXPECT_TRUE(room.positions(0.0f).empty());
  ASSERT_EQ(room.positions(3.0f).size(), 1U);
  EXPECT_FLOAT_EQ(room.nearest_distance(1.0f, 1.0f, 3.0f), 1.0f - p.radius_m);
  EXPECT_EQ(room.nearest_distance(1.0f, 1.0f, 9.5f), kNoOccupant);
}

TEST(Occupants, InvalidPathsAreRejected) {
  Occupants room;
  OccupantPath p;
  EXPECT_NE(room.add(p), nullptr);  // no waypoints
  p = standing(0.0f, 0.0f, 5.0f, 5.0f);
  EXPECT_NE(room.add(p), nullptr);  // leaves when it enters
  p = standing(0.0f, 0.0f, 0.0f, 5.0f);
  p.waypoints.push_back(Waypoint{0.0f, 1.0f, 1.0f});  // same time twice
  EXPECT_NE(room.add(p), nullptr);
  p = standing(std::nanf(""), 0.0f, 0.0f, 5.0f);
  EXPECT_NE(room.add(p), nullptr);
  EXPECT_NE(room.add(walk_past(0.0f, Vec2{0.0f, 0.0f}, Vec2{1.0f, 0.0f}, 0.0f)), nullptr);  // zero speed
  EXPECT_EQ(room.size(), 0U);
}

TEST(Occupants, WalkPastGeneratorMovesAtTheGivenSpeed) {
  const OccupantPath p = walk_past(10.0f, Vec2{-3.0f, 1.0f}, Vec2{3.0f, 1.0f}, 1.2f);
  ASSERT_EQ(p.validate(), nullptr);
  EXPECT_FLOAT_EQ(p.enter_s, 10.0f);
  EXPECT_NEAR(p.leave_s, 15.0f, 1e-4f);
  EXPECT_NEAR(p.position(12.5f).x_m, 0.0f, 1e-4f);
  EXPECT_FLOAT_EQ(p.position(12.5f).y_m, 1.0f);
}

TEST(Occupants, FieldOfViewSectorAndRange) {
  Occupants room;
  ASSERT_EQ(room.add(standing(1.0f, 0.0f, 0.0f, 10.0f)), nullptr);   // straight ahead, 1 m
  ASSERT_EQ(room.add(standing(0.0f, 0.6f, 0.0f, 10.0f)), nullptr);   // beside the sensor, closer
  ASSERT_EQ(room.add(standing(-0.5f, 0.0f, 0.0f, 10.0f)), nullptr);  // behind it
  const ViewCone cone{0.0f, 0.0f, 0.0f, 15.0f, 1.5f};
  ASSERT_EQ(cone.validate(), nullptr);
  EXPECT_NEAR(room.nearest_in_view(cone, 1.0f), 0.8f, 1e-5f);  // only the one ahead, surface distance
  EXPECT_NEAR(room.nearest_distance(0.0f, 0.0f, 1.0f), 0.3f, 1e-5f);
  ViewCone left = cone;
  left.facing_deg = 90.0f;
  EXPECT_NEAR(room.nearest_in_view(left, 1.0f), 0.4f, 1e-5f);
  ViewCone shorter = cone;
  shorter.range_m = 0.5f;
  EXPECT_EQ(room.nearest_in_view(shorter, 1.0f), kNoOccupant);
  // A body whose centre is outside the sector but whose edge overlaps it counts.
  Occupants edge;
  ASSERT_EQ(edge.add(standing(1.0f, 0.4f, 0.0f, 10.0f)), nullptr);  // centre at 21.8 deg, body 10.6 deg wide
  EXPECT_NE(edge.nearest_in_view(cone, 1.0f), kNoOccupant);
  ViewCone narrow = cone;
  narrow.half_angle_deg = 5.0f;
  EXPECT_EQ(edge.nearest_in_view(narrow, 1.0f), kNoOccupant);
}

TEST(Ir, DefaultsValidateAndBadParamsAreRejected) {
  IrParams p;
  EXPECT_EQ(p.validate(), nullptr);
  p.near_m = 2.0f;
  EXPECT_NE(p.validate(), nullptr);
  EXPECT_THROW(IrModel{p}, std::invalid_argument);
  p = IrParams{};
  p.peak_counts = 5000.0f;
  EXPECT_NE(p.validate(), nullptr);
  p = IrParams{};
  p.half_angle_deg = 0.0f;
  EXPECT_NE(p.validate(), nullptr);
}

TEST(Ir, CurveRisesAsOccupantApproachesAndIsContinuousAtRange) {
  const IrParams p;
  IrModel ir(p);
  EXPECT_FLOAT_EQ(ir.occupant_counts(kNoOccupant), 0.0f);
  EXPECT_FLOAT_EQ(ir.occupant_counts(p.range_m + 0.01f), 0.0f);
  EXPECT_NEAR(ir.occupant_counts(p.range_m - 0.001f), 0.0f, 2.0f);
  EXPECT_FLOAT_EQ(ir.occupant_counts(0.05f), p.peak_counts - p.baseline_counts);
  EXPECT_FLOAT_EQ(ir.occupant_counts(p.near_m), p.peak_counts - p.baseline_counts);
  float last = 0.0f;
  for (float d = 1.45f; d > p.near_m + 0.01f; d -= 0.05f) {
    const float c = ir.occupant_counts(d);
    EXPECT_GT(c, last) << d;
    last = c;
  }
  EXPECT_GT(ir.occupant_counts(0.5f), 400.0f);  // a person half a metre away is obvious
}

TEST(Ir, DefaultCurvePassesTheDatasheetsTypicalPoints) {
  // GP2Y0A02YK0F: 0.40 V typical at 150 cm, 2.05 V more at 20 cm, linear in
  // 1/d between; the 12-bit ADC reads against 3.3 V (docs/physics.md).
  const auto counts = [](float volts) { return volts / 3.3f * 4095.0f; };
  const IrParams p;
  IrModel ir(p);
  EXPECT_NEAR(p.baseline_counts + ir.occupant_counts(1.5f), counts(0.40f), 1.0f);
  EXPECT_NEAR(p.baseline_counts + ir.occupant_counts(0.20f), counts(0.40f + 2.05f), 1.0f);
  const float per_inverse_m = (counts(2.45f) - counts(0.40f)) / (1.0f / 0.20f - 1.0f / 1.5f);
  for (const float d : {0.3f, 0.5f, 0.75f, 1.0f, 1.2f}) {
    EXPECT_NEAR(ir.occupant_counts(d), per_inverse_m * (1.0f / d - 1.0f / 1.5f), 1.0f) << d;
  }
  // The rows docs/physics.md states: a person on the axis at 1.0 m and 1.2 m.
  EXPECT_NEAR(ir.occupant_counts(1.0f), 196.0f, 1.0f);
  EXPECT_NEAR(ir.occupant_counts(1.2f), 98.0f, 1.0f);
}

TEST(Ir, ReadingRisesWhenOccupantEntersViewAndReturnsAfterLeaving) {
  IrParams p;  // at the origin, facing +x
  IrModel ir(p, 21U);
  Occupants room;
  // Walks across the sensor's view 0.6 m in front of it: y = -3 m at 20 s,
  // y = 0 at 25 s, y = +3 m at 30 s, then leaves.
  ASSERT_EQ(room.add(walk_past(20.0f, Vec2{0.6f, -3.0f}, Vec2{0.6f, 3.0f}, 0.6f)), nullptr);
  std::vector<uint16_t> before, beside, in_front, after;
  bool seen_during_walk = false;
  for (int i = 1; i <= 900; ++i) {  // 0 .. 45 s
    const float t = 0.05f * static_cast<float>(i);
    ir.update(t, 0.05f, &room);
    const uint16_t r = ir.read_counts();
    if (t < 20.0f) before.push_back(r);
    if (t > 21.0f && t < 22.5f) beside.push_back(r);  // y < -1.5 m: outside the 15 deg sector
    if (t > 24.8f && t < 25.2f) in_front.push_back(r);
    if (t > 31.0f) after.push_back(r);
    if (t > 20.0f && t < 30.0f && ir.occupant_distance_m() < 1.0f) seen_during_walk = true;
  }
  EXPECT_TRUE(seen_during_walk);
  EXPECT_NEAR(stats_of(before).mean, p.baseline_counts, 1.0f);
  EXPECT_NEAR(stats_of(beside).mean, p.baseline_counts, 3.0f);
  EXPECT_GT(stats_of(in_front).mean, p.baseline_counts + 500.0f);
  EXPECT_NEAR(stats_of(in_front).mean, p.baseline_counts + ir.occupant_counts(0.4f), 60.0f);
  EXPECT_NEAR(stats_of(after).mean, p.baseline_counts, 1.0f);
  EXPECT_EQ(ir.occupant_distance_m(), kNoOccupant);
}

TEST(Ir, OccupantOutsideFieldOfViewDoesNotCount) {
  IrParams p;
  p.facing_deg = 90.0f;  // looking along +y
  IrModel ir(p, 5U);
  Occupants room;
  ASSERT_EQ(room.add(standing(0.5f, 0.0f, 0.0f, 100.0f)), nullptr);   // 0.5 m to its side
  ASSERT_EQ(room.add(standing(0.0f, -0.4f, 0.0f, 100.0f)), nullptr);  // right behind it
  float t = 0.0f;
  EXPECT_NEAR(mean_reading(ir, room, t, 400), p.baseline_counts, 1.0f);
  EXPECT_EQ(ir.occupant_distance_m(), kNoOccupant);
}

TEST(Ir, FrondDisturbanceAddsAndNoiseIsSmallAndClamped) {
  IrParams p;
  p.measure_period_s = 0.0f;
  IrModel ir(p, 8U);
  Occupants empty;
  ir.set_disturbance_counts(30.0f);
  std::vector<uint16_t> r;
  for (int i = 1; i <= 2000; ++i) {
    ir.update(0.05f * static_cast<float>(i), 0.05f, &empty);
    r.push_back(ir.read_counts());
  }
  const auto s = stats_of(r);
  EXPECT_NEAR(s.mean, p.baseline_counts + 30.0f, 0.5f);
  EXPECT_NEAR(s.std, p.noise_counts, 0.5f);

  IrParams hot;
  hot.baseline_counts = 4090.0f;
  hot.peak_counts = 4095.0f;
  IrModel sat(hot, 8U);
  sat.set_disturbance_counts(100.0f);
  sat.update(1.0f, 1.0f, &empty);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(sat.read_counts(), 4095U);
}

TEST(Ir, OutputHoldsEachMeasurementUntilTheNext) {
  // The part measures every 38.3 ms on its own clock and holds the result
  // (GP2Y0A02YK0F timing chart): a person who steps in shows in full at the
  // next measurement, never part-way, and a walking person moves the output
  // once a measurement.
  IrParams p;
  p.noise_counts = 0.0f;
  Occupants room;
  ASSERT_EQ(room.add(standing(0.3f, 0.0f, 1.0f, 100.0f)), nullptr);
  const float dt = 0.001f;
  for (uint64_t seed = 1U; seed <= 20U; ++seed) {
    IrModel ir(p, seed);
    float t = 0.9f;
    ir.update(t, t, &room);
    EXPECT_FLOAT_EQ(ir.expected_counts(), p.baseline_counts);
    const float full = p.baseline_counts + ir.occupant_counts(0.1f);
    float seen_at = -1.0f;
    for (int i = 1; i <= 200 && seen_at < 0.0f; ++i) {
      t = 0.9f + dt * static_cast<float>(i);
      ir.update(t, dt, &room);
      const float level = ir.expected_counts();
      if (level != p.baseline_counts) {
        EXPECT_FLOAT_EQ(level, full) << seed;  // the whole step at once
        seen_at = t;
      }
    }
    ASSERT_GT(seen_at, 1.0f - 1e-4f) << seed;
    EXPECT_LE(seen_at - 1.0f, p.measure_period_s + dt) << seed;  // within one measurement
  }
  IrModel ir(p, 5U);
  Occupants walker;
  ASSERT_EQ(walker.add(walk_past(0.0f, Vec2{0.6f, -0.3f}, Vec2{0.6f, 0.3f}, 0.3f)), nullptr);
  int changes = 0;
  float last = ir.expected_counts();
  for (int i = 1; i <= 1000; ++i) {  // 1 s while the walker crosses the beam
    ir.update(0.5f + dt * static_cast<float>(i), dt, &walker);
    if (ir.expected_counts() != last) ++changes;
    last = ir.expected_counts();
  }
  EXPECT_NEAR(changes, 1.0f / p.measure_period_s, 1.5f);
}

TEST(Ir, SameSeedSameReadings) {
  Occupants room;
  ASSERT_EQ(room.add(walk_past(1.0f, Vec2{0.5f, -1.0f}, Vec2{0.5f, 1.0f}, 0.5f)), nullptr);
  IrModel a(IrParams{}, 3U), b(IrParams{}, 3U), c(IrParams{}, 4U);
  bool any_diff = false;
  for (int i = 1; i <= 200; ++i) {
    const float t = 0.05f * static_cast<float>(i);
    a.update(t, 0.05f, &room);
    b.update(t, 0.05f, &room);
    c.update(t, 0.05f, &room);
    const uint16_t ra = a.read_counts(), rb = b.read_counts(), rc = c.read_counts();
    ASSERT_EQ(ra, rb);
    any_diff = any_diff || ra != rc;
  }
  EXPECT_TRUE(any_diff);
}
