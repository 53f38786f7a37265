// board::Hal of one simulated cluster: the board application's sensors and
// actuators on the physical models (firmware/sim/physics), read at the
// virtual time the run loop sets.
#pragma once
#include <cstdint>
#include <vector>

#include "board/board.h"
#include "physics/ir_model.h"
#include "physics/occupants.h"
#include "physics/protocell_model.h"
#include "physics/tentacle_model.h"
#include "scenario.h"

namespace cbla::sim {

// Hal on the physical models of one cluster.
class SimHal final : public board::Hal {
 public:
  SimHal(const Scenario& sc, const BoardSpec& b, uint64_t seed, const uint64_t* clock_us)
      : clock_(clock_us),
        protocell_(protocell_params(sc, b), seed * 1000 + b.id * 10 + 0),
        ir_(ir_params(sc, b), seed * 1000 + b.id * 10 + 1) {
    for (uint8_t k = 0; k < board::kTentacles; ++k)
      tentacles_.emplace_back(sc.tentacle_physics, seed * 1000 + b.id * 10 + 2 + k);
  }
  static physics::ProtocellParams protocell_params(const Scenario& sc, const BoardSpec& b) {
    physics::ProtocellParams p = sc.protocell_physics;
    p.x_m = b.x_m;
    p.y_m = b.y_m;
    return p;
  }
  static physics::IrParams ir_params(const Scenario& sc, const BoardSpec& b) {
    physics::IrParams p = sc.ir_physics;
    p.x_m = b.x_m;
    p.y_m = b.y_m;
    p.facing_deg = b.facing_deg;
    return p;
  }
  void advance(float t, float dt, const physics::Occupants* room, uint8_t n_tentacles) {
    float dist = 0.0f;
    for (uint8_t k = 0; k < n_tentacles; ++k) {
      tentacles_[k].update(t, dt);
      dist += tentacles_[k].ir_disturbance_counts();
    }
    ir_.set_disturbance_counts(dist);
    ir_.update(t, dt, room);
    protocell_.update(t, dt, room);
  }
  void set_room_lux(float lux) { protocell_.set_room_lux(lux); }
  uint64_t now_us() override { return *clock_; }
  uint16_t read_ambient_light() override { return protocell_.read_counts(); }
  uint16_t read_ir() override { return ir_.read_counts(); }
  void set_led_duty(float d) override { protocell_.set_duty(d); }
  void set_sma(uint8_t t, uint8_t w, bool on) override {
    if (t >= board::kTentacles || w >= board::kWiresPerTentacle) return;
    wires_[t][w] = on;
    tentacles_[t].set_drive(wires_[t][0] ? 1.0f : 0.0f, wires_[t][1] ? 1.0f : 0.0f);
  }
  bool read_accel(uint8_t t, board::AccelCounts* out) override {
    if (t >= board::kTentacles) return false;
    const physics::AccelCounts a = tentacles_[t].read_accel();
    out->x = a.x;
    out->y = a.y;
    out->z = a.z;
    return true;
  }
  float wire_temp(uint8_t t, uint8_t w) const {
    return tentacles_[t].wire_temp_c(w == 0 ? physics::SmaWire::kLeft : physics::SmaWire::kRight);
  }

 private:
  const uint64_t* clock_;
  physics::ProtocellModel protocell_;
  physics::IrModel ir_;
  std::vector<physics::TentacleModel> tentacles_;
  bool wires_[board::kTentacles][2] = {};
};

}  // namespace cbla::sim
