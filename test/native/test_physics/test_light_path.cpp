// The default Protocell light path (LED, CdS photoresistor in a divider,
// ADC) against its parts' laws and against the response table of
// docs/physics.md.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "physics/protocell_model.h"

using namespace cbla::physics;

namespace {

struct Row {
  float duty, mean, sd;
};

// The rows between the light-path-table markers of docs/physics.md.
std::vector<Row> docs_table() {
  std::ifstream f(std::string(CBLA_SOURCE_DIR) + "/docs/physics.md");
  std::vector<Row> rows;
  std::string line;
  bool inside = false;
  while (std::getline(f, line)) {
    if (line.find("<!-- light-path-table") != std::string::npos) inside = true;
    if (line.find("<!-- end light-path-table") != std::string::npos) break;
    if (!inside || line.rfind("| ", 0) != 0) continue;
    Row r{};
    char bar = 0;
    std::istringstream in(line);
    if (in >> bar >> r.duty >> bar >> r.mean >> bar >> r.sd) rows.push_back(r);
  }
  return rows;
}

ProtocellParams still_room() {
  ProtocellParams p;
  p.room_drift_sigma_lux = 0.0f;
  return p;
}

// Settles the cell at `duty`, then takes `n` readings one 50 ms period apart.
std::vector<float> readings(ProtocellModel& m, float duty, int n, float* t) {
  m.set_duty(duty);
  for (int k = 0; k < 40; ++k) m.update(*t += 0.05f, 0.05f);
  std::vector<float> out;
  for (int k = 0; k < n; ++k) {
    m.update(*t += 0.05f, 0.05f);
    out.push_back(static_cast<float>(m.read_counts()));
  }
  return out;
}

void mean_sd(const std::vector<float>& v, double* mean, double* sd) {
  double s = 0.0, q = 0.0;
  for (float x : v) s += static_cast<double>(x);
  *mean = s / static_cast<double>(v.size());
  for (float x : v) q += (static_cast<double>(x) - *mean) * (static_cast<double>(x) - *mean);
  *sd = std::sqrt(q / static_cast<double>(v.size()));
}

}  // namespace

TEST(LightPath, DefaultIsTheCdsDividerAndValidates) {
  ProtocellParams p;
  EXPECT_FALSE(p.linear_response);
  EXPECT_EQ(p.validate(), nullptr);
  p.cds_gamma = 0.0f;
  EXPECT_NE(p.validate(), nullptr);
  p = ProtocellParams{};
  p.cds_dark_ohm = p.cds_r10_ohm;  // a dark resistance below the lit one is no photoresistor
  EXPECT_NE(p.validate(), nullptr);
  p = ProtocellParams{};
  p.occupant_shade_fraction = 1.5f;
  EXPECT_NE(p.validate(), nullptr);
  p = ProtocellParams{};
  p.cds_rise_s = std::nanf("");
  EXPECT_NE(p.validate(), nullptr);
}

TEST(LightPath, DividerFollowsThePhotoconductorLaw) {
  const ProtocellParams p;
  const ProtocellModel m(p);
  // Written out independently: R = R10 (E/10)^-gamma || R_dark, counts = 4095 Rd / (Rd + R).
  for (float lux : {5.0f, 50.0f, 200.0f, 550.0f, 5000.0f}) {
    const double r_light = static_cast<double>(p.cds_r10_ohm) *
                           std::pow(static_cast<double>(lux) / 10.0, -static_cast<double>(p.cds_gamma));
    const double r = 1.0 / (1.0 / r_light + 1.0 / static_cast<double>(p.cds_dark_ohm));
    const double rd = static_cast<double>(p.divider_ohm);
    EXPECT_NEAR(static_cast<double>(m.divider_counts(lux)), 4095.0 * rd / (rd + r), 0.05) << lux << " lux";
  }
  // Darkness leaves only the dark resistance: a few counts, never negative.
  EXPECT_NEAR(static_cast<double>(m.divider_counts(0.0f)), 4095.0 * 2700.0 / (2700.0 + 1.0e6), 0.01);
  // Compressive: each further 100 lux of LED light adds fewer counts.
  float last_gain = 1e9f;
  for (float d = 0.0f; d < 100.0f; d += 20.0f) {
    const float gain = m.steady_counts(d + 20.0f, p.room_lux) - m.steady_counts(d, p.room_lux);
    EXPECT_GT(gain, 0.0f);
    EXPECT_LT(gain, last_gain) << "duty " << d;
    last_gain = gain;
  }
}

TEST(LightPath, MeanAndSigmaAtFiveDutiesMatchDocsPhysics) {
  const std::vector<Row> table = docs_table();
  ASSERT_EQ(table.size(), 5U) << "docs/physics.md light-path table not found or changed shape";
  ProtocellModel m(still_room(), 1U);
  float t = 0.0f;
  for (const Row& row : table) {
    double mean = 0.0, sd = 0.0;
    mean_sd(readings(m, row.duty, 20000, &t), &mean, &sd);
    EXPECT_NEAR(mean, static_cast<double>(row.mean), 0.5) << "duty " << row.duty;
    EXPECT_NEAR(sd, static_cast<double>(row.sd), 0.1) << "duty " << row.duty;
    // Noise stays about one code at every duty: the cell averages the PWM.
    EXPECT_LT(sd, 1.5) << "duty " << row.duty;
  }
}

TEST(LightPath, CellLagsBehindTheLedWithItsDatasheetTimes) {
  ProtocellParams p = still_room();
  ProtocellModel m(p, 3U);
  float t = 0.0f;
  m.set_duty(0.0f);
  for (int k = 0; k < 40; ++k) m.update(t += 0.05f, 0.05f);
  const float dark = m.cell_lux();
  m.set_duty(90.0f);
  for (int k = 0; k < 5; ++k) m.update(t += 0.01f, 0.01f);  // one 50 ms period in simulator ticks
  const float full = p.room_lux + 0.9f * p.led_full_lux;
  EXPECT_NEAR((m.cell_lux() - dark) / (full - dark), 1.0f - std::exp(-0.05f / p.cds_rise_s), 1e-3f);
  for (int k = 0; k < 40; ++k) m.update(t += 0.05f, 0.05f);
  const float lit = m.cell_lux();
  m.set_duty(0.0f);
  for (int k = 0; k < 5; ++k) m.update(t += 0.01f, 0.01f);
  // Darkening is slower: 81 % of the way after 50 ms, against 92 % for brightening.
  EXPECT_NEAR((lit - m.cell_lux()) / (lit - dark), 1.0f - std::exp(-0.05f / p.cds_decay_s), 1e-3f);
}

TEST(LightPath, PwmRippleIsSmallAtTheBoardsPwmAndReadAtARandomPhase) {
  ProtocellParams p = still_room();
  ProtocellModel m(p, 5U);
  float t = 0.0f;
  // At the board's 8.8 kHz the ripple is a fraction of one code: the noise is the ADC's.
  m.set_duty(0.0f);
  m.update(t += 0.05f, 0.05f);
  EXPECT_FLOAT_EQ(m.noise_sigma(), p.adc_noise_counts);  // LED off: nothing switches
  m.set_duty(50.0f);
  m.update(t += 0.05f, 0.05f);
  const float at_half = m.noise_sigma();
  m.set_duty(90.0f);
  m.update(t += 0.05f, 0.05f);
  EXPECT_GT(at_half, m.noise_sigma());  // D(1 - D) is largest at half duty
  EXPECT_LT(at_half, 1.2f * p.adc_noise_counts);
  // A slow PWM shows the ripple: uniform over L D(1-D) / (f tau), scaled by the divider's slope.
  ProtocellParams slow = still_room();
  slow.pwm_hz = 200.0f;
  slow.adc_noise_counts = 0.0f;
  ProtocellModel s(slow, 6U);
  double mean = 0.0, sd = 0.0;
  mean_sd(readings(s, 50.0f, 20000, &t), &mean, &sd);
  const float lux = slow.room_lux + 0.5f * slow.led_full_lux;
  const double slope = static_cast<double>(s.divider_counts(lux + 0.5f) - s.divider_counts(lux - 0.5f));
  const double pp = static_cast<double>(slow.led_full_lux) * 0.25 / (200.0 * static_cast<double>(slow.cds_rise_s));
  const double want = slope * pp / std::sqrt(12.0);
  EXPECT_NEAR(sd, want, 0.1 * want);
}

TEST(LightPath, NearbyBodyShadesOnlyTheRoomLight) {
  ProtocellParams p = still_room();
  ProtocellModel m(p, 9U);
  Occupants room;
  OccupantPath body;
  body.waypoints.push_back({0.0f, 0.7f, 0.0f});  // centre 0.7 m away: surface at 0.5 m
  ASSERT_EQ(room.add(body), nullptr);
  m.set_duty(30.0f);
  m.update(0.05f, 0.05f, &room);
  EXPECT_NEAR(m.ambient_level(), p.room_lux * (1.0f - p.occupant_shade_fraction * 0.5f), 1e-3f);
  EXPECT_NEAR(m.led_contribution(30.0f), 0.3f * p.led_full_lux, 1e-3f);
}
