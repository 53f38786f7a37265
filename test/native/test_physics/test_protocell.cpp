#include <gtest/gtest.h>

#include <vector>

#include "physics/protocell_model.h"
#include "stats.h"

using namespace cbla::physics;
using physics_test::stats_of;

namespace {

// These tests are of the abstract linear light path (`linear_response`); the
// default CdS path has its own in test_light_path.cpp.
ProtocellParams linear() {
  ProtocellParams p;
  p.linear_response = true;
  return p;
}

// Protocell loop: 0.05 s per step, one reading per step.
std::vector<uint16_t> run(ProtocellModel& m, float duty, int n, float t0 = 0.0f, const Occupants* room = nullptr) {
  std::vector<uint16_t> out;
  m.set_duty(duty);
  for (int i = 1; i <= n; ++i) {
    m.update(t0 + 0.05f * static_cast<float>(i), 0.05f, room);
    out.push_back(m.read_counts());
  }
  return out;
}

}  // namespace

TEST(Protocell, DefaultsValidateAndBadParamsAreRejected) {
  ProtocellParams p = linear();
  EXPECT_EQ(p.validate(), nullptr);
  p.drift_tau_s = 0.0f;
  EXPECT_NE(p.validate(), nullptr);
  EXPECT_THROW(ProtocellModel{p}, std::invalid_argument);
  p = linear();
  p.band_enabled = true;
  p.band_lo_duty = 70.0f;
  p.band_hi_duty = 60.0f;
  EXPECT_NE(p.validate(), nullptr);
  p = linear();
  p.ambient_counts = std::nanf("");
  EXPECT_NE(p.validate(), nullptr);
}

TEST(Protocell, SameSeedSameReadingsDifferentSeedDiffers) {
  ProtocellModel a(linear(), 42U), b(linear(), 42U), c(linear(), 43U);
  std::vector<uint16_t> ra, rb, rc;
  for (float duty : {0.0f, 30.0f, 75.0f, 100.0f}) {
    for (uint16_t v : run(a, duty, 200)) ra.push_back(v);
    for (uint16_t v : run(b, duty, 200)) rb.push_back(v);
    for (uint16_t v : run(c, duty, 200)) rc.push_back(v);
  }
  EXPECT_EQ(ra, rb);
  EXPECT_NE(ra, rc);
}

TEST(Protocell, ReadingRisesMonotonicallyWithDuty) {
  ProtocellParams p = linear();
  p.drift_sigma_counts = 0.0f;
  ProtocellModel m(p);
  float last = -1.0f;
  for (int d = 0; d <= 100; d += 5) {
    const float c = m.led_contribution(static_cast<float>(d));
    EXPECT_GT(c, last) << "duty " << d;
    last = c;
  }
  EXPECT_FLOAT_EQ(m.led_contribution(0.0f), 0.0f);
  EXPECT_FLOAT_EQ(m.led_contribution(100.0f), p.led_max_counts);
  // PWM dimming: by default light is proportional to duty...
  EXPECT_NEAR(m.led_contribution(50.0f), 0.5f * p.led_max_counts, 1.0f);
  EXPECT_NEAR(m.led_contribution(20.0f), 0.2f * p.led_max_counts, 1.0f);
  // ...and led_gamma bends the curve: gamma > 1 gives less than half the light at half duty.
  ProtocellParams bent = p;
  bent.led_gamma = 1.3f;
  const ProtocellModel b(bent);
  EXPECT_LT(b.led_contribution(50.0f), 0.5f * p.led_max_counts);
  EXPECT_GT(b.led_contribution(50.0f), 0.3f * p.led_max_counts);
  const auto s10 = stats_of(run(m, 10.0f, 500));
  const auto s90 = stats_of(run(m, 90.0f, 500));
  EXPECT_NEAR(s10.mean, p.ambient_counts + m.led_contribution(10.0f), 2.0f);
  EXPECT_NEAR(s90.mean, p.ambient_counts + m.led_contribution(90.0f), 10.0f);
}

TEST(Protocell, NoiseAtHighDutyMuchLargerThanAtLowDuty) {
  ProtocellModel m(linear(), 7U);
  const auto s0 = stats_of(run(m, 0.0f, 4000));
  const auto s10 = stats_of(run(m, 10.0f, 4000));
  const auto s90 = stats_of(run(m, 90.0f, 4000));
  const auto s100 = stats_of(run(m, 100.0f, 4000));
  // Documented figures: ~2 counts at duty 0, ~60 at duty 100. The measured
  // spread includes the slow ambient drift (5 counts stationary std, mostly
  // frozen over 200 s), so allow a few counts on the low end.
  EXPECT_LT(s0.std, 8.0f);
  EXPECT_NEAR(s100.std, 60.0f, 8.0f);
  EXPECT_GT(s90.std, 5.0f * s10.std);
}

TEST(Protocell, SaturatesAt4095AndClampsAtZero) {
  ProtocellParams bright = linear();
  bright.ambient_counts = 2000.0f;  // LED light alone would push beyond full scale
  ProtocellModel m(bright, 3U);
  const auto full = stats_of(run(m, 100.0f, 500));
  EXPECT_EQ(full.max, 4095.0f);
  EXPECT_EQ(full.min, 4095.0f);

  ProtocellParams dark = linear();
  dark.ambient_counts = 0.0f;
  dark.drift_sigma_counts = 0.0f;
  dark.noise_floor_counts = 20.0f;
  ProtocellModel d(dark, 3U);
  const auto r = run(d, 0.0f, 2000);
  int zeros = 0;
  for (uint16_t v : r) zeros += v == 0U ? 1 : 0;
  // Half of a zero-mean noise lands below zero and must read exactly 0.
  EXPECT_NEAR(static_cast<float>(zeros) / 2000.0f, 0.5f, 0.05f);
  EXPECT_GT(stats_of(r).max, 20.0f);
}

TEST(Protocell, UnlearnableBandGivesWideSpreadOnlyInsideIt) {
  ProtocellParams p = linear();
  p.band_enabled = true;
  p.band_lo_duty = 40.0f;
  p.band_hi_duty = 60.0f;
  ProtocellModel m(p, 11U);
  const auto inside = stats_of(run(m, 50.0f, 3000));
  const auto edge = stats_of(run(m, 40.0f, 1000));
  const auto below = stats_of(run(m, 39.0f, 1000));
  const auto above = stats_of(run(m, 61.0f, 1000));
  // Uniform over 0..4095 has std 4096/sqrt(12) ~ 1182.
  EXPECT_NEAR(inside.std, 1182.0f, 60.0f);
  EXPECT_LT(inside.min, 100.0f);
  EXPECT_GT(inside.max, 3995.0f);
  EXPECT_GT(edge.std, 1000.0f);
  EXPECT_LT(below.std, 40.0f);
  EXPECT_LT(above.std, 50.0f);
}

TEST(Protocell, AmbientDriftStaysBoundedAndMoves) {
  ProtocellParams p = linear();
  p.noise_floor_counts = 0.0f;
  p.drift_sigma_counts = 10.0f;
  p.drift_tau_s = 30.0f;
  ProtocellModel m(p, 5U);
  std::vector<float> level;
  for (int i = 1; i <= 200000; ++i) {  // 10000 s of 0.05 s steps
    m.update(0.05f * static_cast<float>(i), 0.05f);
    if (i % 100 == 0) level.push_back(m.ambient_level());
  }
  const auto s = stats_of(level);
  EXPECT_NEAR(s.mean, p.ambient_counts, 4.0f);
  EXPECT_NEAR(s.std, p.drift_sigma_counts, 2.5f);
}

TEST(Protocell, SlowSinusoidFollowsVirtualTime) {
  ProtocellParams p = linear();
  p.drift_sigma_counts = 0.0f;
  p.drift_sine_amplitude_counts = 50.0f;
  p.drift_sine_period_s = 100.0f;
  ProtocellModel m(p);
  m.update(25.0f, 0.05f);
  EXPECT_NEAR(m.ambient_level(), p.ambient_counts + 50.0f, 0.5f);
  m.update(75.0f, 0.05f);
  EXPECT_NEAR(m.ambient_level(), p.ambient_counts - 50.0f, 0.5f);
}

TEST(Protocell, NearbyOccupantShadesTheSensor) {
  ProtocellParams p = linear();
  p.drift_sigma_counts = 0.0f;
  p.x_m = 1.0f;
  ProtocellModel m(p);
  Occupants room;
  OccupantPath stand;
  stand.enter_s = 10.0f;
  stand.leave_s = 20.0f;
  stand.waypoints.push_back(Waypoint{0.0f, 1.6f, 0.0f});  // surface 0.4 m away
  ASSERT_EQ(room.add(stand), nullptr);
  m.update(5.0f, 0.05f, &room);
  EXPECT_FLOAT_EQ(m.ambient_level(), p.ambient_counts);
  m.update(15.0f, 0.05f, &room);
  EXPECT_NEAR(m.ambient_level(), p.ambient_counts + p.occupant_shift_counts * 0.6f, 0.01f);
  m.update(25.0f, 0.05f, &room);
  EXPECT_FLOAT_EQ(m.ambient_level(), p.ambient_counts);
}

TEST(Protocell, DutyInputIsClampedAndNanSafe) {
  ProtocellModel m;
  m.set_duty(150.0f);
  EXPECT_FLOAT_EQ(m.duty(), 100.0f);
  m.set_duty(-3.0f);
  EXPECT_FLOAT_EQ(m.duty(), 0.0f);
  m.set_duty(std::nanf(""));
  EXPECT_FLOAT_EQ(m.duty(), 0.0f);
}
