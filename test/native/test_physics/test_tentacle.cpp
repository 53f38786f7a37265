#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <vector>

#include "physics/tentacle_model.h"
#include "stats.h"

using namespace cbla::physics;
using physics_test::stats_of;

namespace {

constexpr float kStep = 0.1f;       // accelerometer sampling period of the node
constexpr float kLoop = 12.5f;      // Tentacle loop period
constexpr float kDriveTime = 3.5f;  // wires on, then released for the rest of the loop

void advance(TentacleModel& m, float& t, float duration) {
  const int n = static_cast<int>(std::lround(duration / kStep));
  for (int i = 0; i < n; ++i) {
    t += kStep;
    m.update(t, kStep);
  }
}

// One Tentacle loop from rest: drive for kDriveTime, release, mean of the
// accelerometer sampled every 0.1 s over the 12.5 s loop.
AccelMean loop_mean(TentacleAction action, uint64_t seed) {
  TentacleModel m(TentacleParams{}, seed);
  AccelAverager avg;
  m.set_action(action);
  for (int i = 1; i <= static_cast<int>(std::lround(kLoop / kStep)); ++i) {
    const float t = kStep * static_cast<float>(i);
    if (t > kDriveTime) m.set_action(TentacleAction::kRest);
    m.update(t, kStep);
    avg.add(m.read_accel());
  }
  return avg.mean();
}

float distance(const AccelMean& a, const AccelMean& b) {
  const float dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

TEST(Tentacle, DefaultsValidateAndBadParamsAreRejected) {
  TentacleParams p;
  EXPECT_EQ(p.validate(), nullptr);
  p.transform_finish_c = p.transform_start_c;
  EXPECT_NE(p.validate(), nullptr);
  p = TentacleParams{};
  p.max_substep_s = 0.1f;  // too coarse for a 1 Hz oscillator with explicit steps
  EXPECT_NE(p.validate(), nullptr);
  EXPECT_THROW(TentacleModel{p}, std::invalid_argument);
  p = TentacleParams{};
  p.thermal_tau_s = -1.0f;
  EXPECT_NE(p.validate(), nullptr);
}

TEST(Tentacle, WireHeatsAndCoolsWithTheDocumentedTimeConstant) {
  const TentacleParams p;
  TentacleModel m(p);
  float t = 0.0f;
  EXPECT_FLOAT_EQ(m.wire_temp_c(SmaWire::kLeft), p.ambient_c);
  m.set_drive(1.0f, 0.0f);
  advance(m, t, p.thermal_tau_s);
  const float one_tau = 1.0f - std::exp(-1.0f);  // 63.2 %
  EXPECT_NEAR(m.wire_temp_c(SmaWire::kLeft) - p.ambient_c, one_tau * p.full_drive_rise_c, 0.5f);
  EXPECT_FLOAT_EQ(m.wire_temp_c(SmaWire::kRight), p.ambient_c);  // undriven wire stays cold

  advance(m, t, 12.0f * p.thermal_tau_s);  // essentially at steady state
  const float hot = m.wire_temp_c(SmaWire::kLeft);
  EXPECT_NEAR(hot, p.ambient_c + p.full_drive_rise_c, 0.1f);
  m.set_drive(0.0f, 0.0f);
  advance(m, t, p.thermal_tau_s);
  EXPECT_NEAR((m.wire_temp_c(SmaWire::kLeft) - p.ambient_c) / (hot - p.ambient_c), std::exp(-1.0f), 0.005f);

  // Half duty settles halfway (PWM average power).
  m.set_drive(0.5f, 0.5f);
  advance(m, t, 15.0f * p.thermal_tau_s);
  EXPECT_NEAR(m.wire_temp_c(SmaWire::kRight), p.ambient_c + 0.5f * p.full_drive_rise_c, 0.1f);
}

TEST(Tentacle, ActuateAndRecoverCycleTakesAboutTwelveSeconds) {
  TentacleModel m;
  float t = 0.0f;
  m.set_action(TentacleAction::kCentre);
  advance(m, t, kDriveTime);
  EXPECT_GT(m.contraction(SmaWire::kLeft), 0.95f);
  EXPECT_GT(m.lowering_deg(), 20.0f);
  m.set_action(TentacleAction::kRest);
  float back_at = -1.0f;
  while (t < 30.0f) {
    advance(m, t, kStep);
    if (back_at < 0.0f && m.contraction(SmaWire::kLeft) < 0.01f && std::fabs(m.lowering_deg()) < 1.0f) back_at = t;
  }
  EXPECT_GT(back_at, 9.0f);
  EXPECT_LT(back_at, 13.5f);
}

TEST(Tentacle, RestKeepsFrondStillAtGravity) {
  TentacleModel m(TentacleParams{}, 9U);
  std::vector<int> x, y, z;
  for (int i = 1; i <= 500; ++i) {
    m.update(0.1f * static_cast<float>(i), 0.1f);
    const AccelCounts a = m.read_accel();
    x.push_back(a.x);
    y.push_back(a.y);
    z.push_back(a.z);
  }
  EXPECT_FLOAT_EQ(m.lateral_deg(), 0.0f);
  EXPECT_FLOAT_EQ(m.lowering_deg(), 0.0f);
  EXPECT_NEAR(stats_of(x).mean, 0.0f, 0.5f);
  EXPECT_NEAR(stats_of(y).mean, 0.0f, 0.5f);
  EXPECT_NEAR(stats_of(z).mean, kAdxl345LsbPerG, 0.5f);
  EXPECT_NEAR(stats_of(z).std, TentacleParams{}.accel_noise_counts, 0.4f);
  EXPECT_LT(m.ir_disturbance_counts(), 1e-3f);
}

TEST(Tentacle, RestPoseTiltShowsInGravity) {
  TentacleParams p;
  p.rest_lowering_deg = 20.0f;
  TentacleModel m(p);
  m.update(1.0f, 1.0f);
  const AccelMean e = m.expected_accel_counts();
  EXPECT_NEAR(e.x, 0.0f, 1e-3f);
  EXPECT_NEAR(e.y, 256.0f * std::sin(deg_to_rad(20.0f)), 0.01f);
  EXPECT_NEAR(e.z, 256.0f * std::cos(deg_to_rad(20.0f)), 0.01f);
}

TEST(Tentacle, LeftAndRightDeflectOppositeWaysCentreLowersStraight) {
  const AccelMean rest = loop_mean(TentacleAction::kRest, 1U);
  const AccelMean left = loop_mean(TentacleAction::kLeft, 1U);
  const AccelMean right = loop_mean(TentacleAction::kRight, 1U);
  const AccelMean centre = loop_mean(TentacleAction::kCentre, 1U);
  EXPECT_LT(left.x, -20.0f);
  EXPECT_GT(right.x, 20.0f);
  EXPECT_NEAR(left.x + right.x, 0.0f, 1.5f);  // mirror images
  EXPECT_NEAR(left.y, right.y, 1.5f);
  EXPECT_NEAR(centre.x, 0.0f, 1.0f);    // no sideways deflection
  EXPECT_GT(centre.y, left.y + 10.0f);  // lowered further than one wire
  EXPECT_GT(left.y, rest.y + 10.0f);
  EXPECT_LT(centre.z, rest.z - 4.0f);  // gravity moves off the z axis
}

TEST(Tentacle, HeldPoseReadsPureGravity) {
  TentacleModel m;
  float t = 0.0f;
  m.set_action(TentacleAction::kLeft);
  advance(m, t, 60.0f);  // wire hot, frond settled: no motion term left
  const AccelMean e = m.expected_accel_counts();
  EXPECT_NEAR(std::sqrt(e.x * e.x + e.y * e.y + e.z * e.z), 256.0f, 0.05f);
  EXPECT_NEAR(m.lateral_deg(), TentacleParams{}.lateral_gain_deg, 0.01f);
  EXPECT_NEAR(m.lowering_deg(), 0.5f * TentacleParams{}.lowering_gain_deg, 0.01f);
  EXPECT_GT(m.ir_disturbance_counts(), 20.0f);  // deflected frond is seen by the IR sensor
  EXPECT_LT(m.ir_disturbance_counts(), 60.0f);  // but only slightly
}

TEST(Tentacle, LoopAveragesOfTheFourActionsDifferFarMoreThanTheNoise) {
  const std::array<TentacleAction, 4> actions = {TentacleAction::kRest, TentacleAction::kLeft, TentacleAction::kRight,
                                                 TentacleAction::kCentre};
  std::array<AccelMean, 4> means{};
  float spread = 0.0f;  // largest run-to-run std of a loop mean, any axis
  for (std::size_t a = 0; a < actions.size(); ++a) {
    std::vector<float> xs, ys, zs;
    for (uint64_t seed = 1; seed <= 8; ++seed) {
      const AccelMean m = loop_mean(actions[a], seed);
      xs.push_back(m.x);
      ys.push_back(m.y);
      zs.push_back(m.z);
    }
    means[a] = AccelMean{stats_of(xs).mean, stats_of(ys).mean, stats_of(zs).mean};
    spread = std::fmax(spread, std::fmax(stats_of(xs).std, std::fmax(stats_of(ys).std, stats_of(zs).std)));
  }
  EXPECT_GT(spread, 0.0f);  // the noise is really there
  for (std::size_t a = 0; a < means.size(); ++a) {
    for (std::size_t b = a + 1; b < means.size(); ++b) {
      EXPECT_GT(distance(means[a], means[b]), 20.0f * spread) << "actions " << a << " vs " << b;
    }
  }
}

TEST(Tentacle, SampleMeanHelperMatchesManualAveraging) {
  TentacleModel a(TentacleParams{}, 4U), b(TentacleParams{}, 4U);
  a.set_action(TentacleAction::kRight);
  b.set_action(TentacleAction::kRight);
  const AccelMean ma = sample_mean(a, 0.0f, kLoop, kStep);
  AccelAverager avg;
  for (int i = 1; i <= 125; ++i) {
    b.update(kStep * static_cast<float>(i), kStep);
    avg.add(b.read_accel());
  }
  EXPECT_EQ(avg.count(), 125U);
  const AccelMean mb = avg.mean();
  EXPECT_FLOAT_EQ(ma.x, mb.x);
  EXPECT_FLOAT_EQ(ma.y, mb.y);
  EXPECT_FLOAT_EQ(ma.z, mb.z);
}

TEST(Tentacle, SameSeedSameReadings) {
  TentacleModel a(TentacleParams{}, 77U), b(TentacleParams{}, 77U), c(TentacleParams{}, 78U);
  bool any_diff = false;
  for (int i = 1; i <= 300; ++i) {
    const auto action = static_cast<TentacleAction>((i / 60) % 4);
    a.set_action(action);
    b.set_action(action);
    c.set_action(action);
    const float t = 0.1f * static_cast<float>(i);
    a.update(t, 0.1f);
    b.update(t, 0.1f);
    c.update(t, 0.1f);
    const AccelCounts ra = a.read_accel(), rb = b.read_accel(), rc = c.read_accel();
    ASSERT_EQ(ra.x, rb.x);
    ASSERT_EQ(ra.y, rb.y);
    ASSERT_EQ(ra.z, rb.z);
    any_diff = any_diff || ra.x != rc.x || ra.y != rc.y || ra.z != rc.z;
  }
  EXPECT_TRUE(any_diff);
}

TEST(Tentacle, DriveInputsAreClampedAndNanSafe) {
  TentacleModel m;
  m.set_drive(2.0f, std::nanf(""));
  EXPECT_FLOAT_EQ(m.drive(SmaWire::kLeft), 1.0f);
  EXPECT_FLOAT_EQ(m.drive(SmaWire::kRight), 0.0f);
  m.update(1.0f, std::nanf(""));  // ignored
  EXPECT_FLOAT_EQ(m.wire_temp_c(SmaWire::kLeft), TentacleParams{}.ambient_c);
}
