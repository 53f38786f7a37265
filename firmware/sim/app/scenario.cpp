#include "scenario.h"

#include <sys/stat.h>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <vector>

namespace cbla::sim {

using nlohmann::json;

namespace {

[[noreturn]] void fail(const std::string& where, const std::string& what) { throw ScenarioError(where + ": " + what); }

void check_keys(const json& j, const std::string& where, const std::set<std::string>& allowed) {
  if (!j.is_object()) fail(where, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!allowed.count(it.key())) fail(where + "." + it.key(), "unknown field");
  }
}

double num(const json& j, const std::string& where, double lo, double hi) {
  if (!j.is_number()) fail(where, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream os;
    os << "must be in [" << lo << ", " << hi << "], got " << v;
    fail(where, os.str());
  }
  return v;
}

// A whole number in [lo, hi] (1 and 1.0 are fine, 1.5 is not).
uint64_t integer(const json& j, const std::string& where, double lo, double hi) {
  const double v = num(j, where, lo, hi);
  if (std::floor(v) != v) fail(where, "must be a whole number");
  return static_cast<uint64_t>(v);
}

float numf(const json& j, const std::string& where, double lo, double hi) {
  return static_cast<float>(num(j, where, lo, hi));
}

bool boolean(const json& j, const std::string& where) {
  if (!j.is_boolean()) fail(where, "must be true or false");
  return j.get<bool>();
}

physics::Vec2 point(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 2) fail(where, "must be [x_m, y_m]");
  return physics::Vec2{numf(j[0], where + "[0]", -1000, 1000), numf(j[1], where + "[1]", -1000, 1000)};
}

std::vector<std::pair<std::string, float>> param_list(const json& j, const std::string& where) {
  if (!j.is_object()) fail(where, "must be an object of parameter name -> value");
  std::vector<std::pair<std::string, float>> out;
  for (auto it = j.begin(); it != j.end(); ++it) {
    cbla::ParamId id;
    if (!cbla::param_id_from_name(it.key().c_str(), &id)) fail(where + "." + it.key(), "unknown engine parameter");
    const json& v = it.value();
    float f;
    if (v.is_boolean())
      f = v.get<bool>() ? 1.0f : 0.0f;
    else
      f = numf(v, where + "." + it.key(), -1e9, 1e9);
    out.emplace_back(it.key(), f);
  }
  return out;
}

// Physics overrides: a table of field name -> pointer.
template <typename T>
void apply_fields(const json& j, const std::string& where, const std::vector<std::pair<const char*, T*>>& floats,
                  const std::vector<std::pair<const char*, bool*>>& bools = {}) {
  if (!j.is_object()) fail(where, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool found = false;
    for (auto& f : floats) {
      if (it.key() == f.first) {
        *f.second = numf(it.value(), where + "." + it.key(), -1e6, 1e6);
        found = true;
      }
    }
    for (auto& b : bools) {
      if (it.key() == b.first) {
        *b.second = boolean(it.value(), where + "." + it.key());
        found = true;
      }
    }
    if (!found) fail(where + "." + it.key(), "unknown physics field");
  }
}

physics::OccupantPath occupant(const json& j, const std::string& where) {
  physics::OccupantPath p;
  if (j.contains("walk_past")) {
    check_keys(j, where, {"walk_past"});
    const json& w = j["walk_past"];
    check_keys(w, where + ".walk_past", {"start_s", "from", "to", "speed_mps", "radius_m"});
    for (const char* k : {"start_s", "from", "to", "speed_mps"})
      if (!w.contains(k)) fail(where + ".walk_past." + k, "missing");
    const float r = w.contains("radius_m") ? numf(w["radius_m"], where + ".walk_past.radius_m", 0.01, 2) : 0.2f;
    p = physics::walk_past(numf(w["start_s"], where + ".walk_past.start_s", 0, 1e7),
                           point(w["from"], where + ".walk_past.from"), point(w["to"], where + ".walk_past.to"),
                           numf(w["speed_mps"], where + ".walk_past.speed_mps", 0.01, 10), r);
  } else {
    check_keys(j, where, {"enter_s", "leave_s", "radius_m", "waypoints"});
    if (j.contains("enter_s")) p.enter_s = numf(j["enter_s"], where + ".enter_s", 0, 1e7);
    if (j.contains("leave_s") && !j["leave_s"].is_null()) p.leave_s = numf(j["leave_s"], where + ".leave_s", 0, 1e7);
    if (j.contains("radius_m")) p.radius_m = numf(j["radius_m"], where + ".radius_m", 0.01, 2);
    if (!j.contains("waypoints") || !j["waypoints"].is_array() || j["waypoints"].empty())
      fail(where + ".waypoints", "must be a non-empty array of [t_s, x_m, y_m]");
    size_t i = 0;
    for (const json& w : j["waypoints"]) {
      const std::string wh = where + ".waypoints[" + std::to_string(i++) + "]";
      if (!w.is_array() || w.size() != 3) fail(wh, "must be [t_s, x_m, y_m]");
      p.waypoints.push_back(
          physics::Waypoint{numf(w[0], wh, 0, 1e7), numf(w[1], wh, -1000, 1000), numf(w[2], wh, -1000, 1000)});
    }
  }
  if (const char* e = p.validate()) fail(where, e);
  return p;
}

}  // namespace

std::string resolve_scenario_path(const std::string& arg, const std::string& scenarios_dir) {
  struct stat st;
  if (stat(arg.c_str(), &st) == 0 && S_ISREG(st.st_mode)) return arg;
  if (arg.find('/') == std::string::npos) {
    std::string p =
        scenarios_dir + "/" + arg + (arg.size() > 5 && arg.substr(arg.size() - 5) == ".json" ? "" : ".json");
    if (stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode)) return p;
  }
  throw ScenarioError("scenario '" + arg + "' is neither a file nor a name in " + scenarios_dir);
}

Scenario load_scenario(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ScenarioError(path + ": cannot open");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_scenario(ss.str(), path);
}

cbla::EngineParams build_params(cbla::EngineParams p, bool idle, const std::vector<std::pair<std::string, float>>& a,
                                const std::vector<std::pair<std::string, float>>& b, const std::string& what) {
  p.idle_enabled = idle;
  for (const auto* list : {&a, &b}) {
    for (const auto& kv : *list) {
      cbla::ParamId id;
      bool known = false;
      if (!cbla::param_id_from_name(kv.first.c_str(), &id)) fail(what + "." + kv.first, "unknown engine parameter");
      const cbla::ParamError e = cbla::param_set(p, id, kv.second, &known);
      if (e != cbla::ParamError::kOk) fail(what + "." + kv.first, std::string("rejected: ") + cbla::describe(e));
    }
  }
  return p;
}

Scenario parse_scenario(const std::string& text, const std::string& origin) {
  json j;
  // nlohmann keeps the last of two equal keys; a scenario that says
  // "duration_s" twice is a mistake to name, not a value to pick silently.
  std::vector<std::set<std::string>> keys_seen;  // per open object
  std::vector<std::string> last_key{""};         // per depth: the key being read, for the message
  auto no_duplicates = [&](int depth, json::parse_event_t event, json& parsed) {
    const size_t d = static_cast<size_t>(depth < 0 ? 0 : depth);
    if (last_key.size() <= d + 1U) last_key.resize(d + 2U);
    if (event == json::parse_event_t::object_start) {
      keys_seen.emplace_back();
    } else if (event == json::parse_event_t::object_end) {
      if (!keys_seen.empty()) keys_seen.pop_back();
    } else if (event == json::parse_event_t::key && !keys_seen.empty()) {
      const std::string key = parsed.get<std::string>();
      if (!keys_seen.back().insert(key).second) {
        const std::string& outer = d >= 1U ? last_key[d - 1U] : last_key[0];
        fail(origin, "duplicate key \"" + key + "\"" + (outer.empty() || d <= 1U ? "" : " (in \"" + outer + "\")"));
      }
      last_key[d] = key;
    }
    return true;
  };
  try {
    j = json::parse(text, no_duplicates);
  } catch (const json::exception& e) {  // syntax, and numbers beyond double (1e999: out_of_range)
    throw ScenarioError(origin + ": not valid JSON: " + e.what());
  }
  Scenario s;
  const std::string& w = origin;
  check_keys(j, w,
             {"name",
              "description",
              "duration_s",
              "seed",
              "tick_s",
              "tree_snapshot_every_s",
              "idle",
              "boards",
              "params",
              "physics",
              "safety",
              "occupants",
              "bus",
              "sma_activation_s",
              "neighbour_timeout_s",
              "telemetry_every",
              "protocell_candidate_span",
              "protocell_inputs",
              "power_cycles",
              "virtual_inputs",
              "light_events"});
  if (j.contains("name")) {
    if (!j["name"].is_string()) fail(w + ".name", "must be a string");
    s.name = j["name"].get<std::string>();
  }
  if (j.contains("description")) {
    if (!j["description"].is_string()) fail(w + ".description", "must be a string");
    s.description = j["description"].get<std::string>();
  }
  if (!j.contains("duration_s")) fail(w + ".duration_s", "missing");
  s.duration_s = num(j["duration_s"], w + ".duration_s", 0.1, 7 * 24 * 3600.0);
  if (j.contains("seed")) s.seed = integer(j["seed"], w + ".seed", 0, 4294967295.0);
  if (j.contains("tick_s")) s.tick_s = numf(j["tick_s"], w + ".tick_s", 0.001, 0.05);
  if (j.contains("tree_snapshot_every_s"))
    s.tree_every_s = numf(j["tree_snapshot_every_s"], w + ".tree_snapshot_every_s", 0, 1e6);
  if (j.contains("telemetry_every"))
    s.telemetry_every = static_cast<int>(integer(j["telemetry_every"], w + ".telemetry_every", 1, 100000));
  if (j.contains("idle")) s.idle = boolean(j["idle"], w + ".idle");
  if (j.contains("sma_activation_s"))
    s.sma_activation_s = numf(j["sma_activation_s"], w + ".sma_activation_s", 0.1, 10);
  if (j.contains("neighbour_timeout_s"))
    s.neighbour_timeout_s = numf(j["neighbour_timeout_s"], w + ".neighbour_timeout_s", 0.01, 60);
  if (j.contains("protocell_inputs")) {
    s.protocell_inputs = static_cast<uint8_t>(integer(j["protocell_inputs"], w + ".protocell_inputs", 1, 3));
  }
  if (j.contains("virtual_inputs")) s.virtual_inputs = boolean(j["virtual_inputs"], w + ".virtual_inputs");
  if (j.contains("protocell_candidate_span"))
    s.protocell_candidate_span = numf(j["protocell_candidate_span"], w + ".protocell_candidate_span", 0, 100);
  if (j.contains("params")) {
    check_keys(j["params"], w + ".params", {"protocell", "tentacle"});
    if (j["params"].contains("protocell"))
      s.protocell_params = param_list(j["params"]["protocell"], w + ".params.protocell");
    if (j["params"].contains("tentacle"))
      s.tentacle_params = param_list(j["params"]["tentacle"], w + ".params.tentacle");
  }
  if (!j.contains("boards") || !j["boards"].is_array() || j["boards"].empty())
    fail(w + ".boards", "must be a non-empty array");
  if (j["boards"].size() > 126) fail(w + ".boards", "at most 126 boards (ids 1..126)");
  std::set<int> ids;
  size_t bi = 0;
  for (const json& b : j["boards"]) {
    const std::string bw = w + ".boards[" + std::to_string(bi++) + "]";
    check_keys(b, bw, {"id", "position", "facing_deg", "nodes", "neighbours", "params"});
    BoardSpec spec;
    if (!b.contains("id")) fail(bw + ".id", "missing");
    spec.id = static_cast<uint8_t>(integer(b["id"], bw + ".id", 1, 126));
    if (!ids.insert(spec.id).second) fail(bw + ".id", "duplicate board id");
    if (b.contains("position")) {
      const physics::Vec2 p = point(b["position"], bw + ".position");
      spec.x_m = p.x_m;
      spec.y_m = p.y_m;
    }
    if (b.contains("facing_deg")) spec.facing_deg = numf(b["facing_deg"], bw + ".facing_deg", -360, 360);
    if (b.contains("nodes")) {
      if (!b["nodes"].is_array()) fail(bw + ".nodes", "must be an array of \"protocell\" / \"tentacle\"");
      spec.protocell = false;
      spec.tentacles = 0;
      for (const json& n : b["nodes"]) {
        if (n == "protocell") {
          if (spec.protocell) fail(bw + ".nodes", "at most one protocell");
          spec.protocell = true;
        } else if (n == "tentacle") {
          if (++spec.tentacles > board::kTentacles) fail(bw + ".nodes", "at most 3 tentacles");
        } else {
          fail(bw + ".nodes", "unknown node type " + n.dump());
        }
      }
      if (!spec.protocell && spec.tentacles == 0) fail(bw + ".nodes", "a board needs at least one node");
    }
    if (b.contains("neighbours")) {
      if (!b["neighbours"].is_array() || b["neighbours"].size() > board::kMaxNeighbours)
        fail(bw + ".neighbours", "must be an array of at most 8 board ids");
      for (const json& n : b["neighbours"])
        spec.neighbours.push_back(static_cast<uint8_t>(integer(n, bw + ".neighbours", 1, 126)));
    }
    if (b.contains("params")) {
      check_keys(b["params"], bw + ".params", {"protocell", "tentacle"});
      if (b["params"].contains("protocell"))
        spec.protocell_params = param_list(b["params"]["protocell"], bw + ".params.protocell");
      if (b["params"].contains("tentacle"))
        spec.tentacle_params = param_list(b["params"]["tentacle"], bw + ".params.tentacle");
    }
    s.boards.push_back(spec);
  }
  for (const BoardSpec& b : s.boards) {
    for (uint8_t n : b.neighbours) {
      if (!ids.count(n) || n == b.id)
        fail(w + ".boards", "board " + std::to_string(b.id) + " lists unknown neighbour " + std::to_string(n));
    }
  }
  if (j.contains("physics")) {
    const json& p = j["physics"];
    check_keys(p, w + ".physics", {"protocell", "tentacle", "ir"});
    auto& pp = s.protocell_physics;
    if (p.contains("protocell"))
      apply_fields<float>(p["protocell"], w + ".physics.protocell",
                          {{"ambient_counts", &pp.ambient_counts},
                           {"drift_sigma_counts", &pp.drift_sigma_counts},
                           {"drift_tau_s", &pp.drift_tau_s},
                           {"drift_sine_amplitude_counts", &pp.drift_sine_amplitude_counts},
                           {"drift_sine_period_s", &pp.drift_sine_period_s},
                           {"led_max_counts", &pp.led_max_counts},
                           {"led_gamma", &pp.led_gamma},
                           {"noise_floor_counts", &pp.noise_floor_counts},
                           {"noise_per_count", &pp.noise_per_count},
                           {"occupant_shift_counts", &pp.occupant_shift_counts},
                           {"occupant_range_m", &pp.occupant_range_m},
                           {"band_lo_duty", &pp.band_lo_duty},
                           {"band_hi_duty", &pp.band_hi_duty},
                           {"band_min_counts", &pp.band_min_counts},
                           {"band_max_counts", &pp.band_max_counts},
                           {"room_lux", &pp.room_lux},
                           {"room_drift_sigma_lux", &pp.room_drift_sigma_lux},
                           {"room_sine_amplitude_lux", &pp.room_sine_amplitude_lux},
                           {"occupant_shade_fraction", &pp.occupant_shade_fraction},
                           {"led_full_lux", &pp.led_full_lux},
                           {"pwm_hz", &pp.pwm_hz},
                           {"cds_r10_ohm", &pp.cds_r10_ohm},
                           {"cds_gamma", &pp.cds_gamma},
                           {"cds_dark_ohm", &pp.cds_dark_ohm},
                           {"cds_rise_s", &pp.cds_rise_s},
                           {"cds_decay_s", &pp.cds_decay_s},
                           {"divider_ohm", &pp.divider_ohm},
                           {"adc_noise_counts", &pp.adc_noise_counts}},
                          {{"band_enabled", &pp.band_enabled}, {"linear_response", &pp.linear_response}});
    if (const char* e = pp.validate()) fail(w + ".physics.protocell", e);
    auto& tp = s.tentacle_physics;
    if (p.contains("tentacle"))
      apply_fields<float>(p["tentacle"], w + ".physics.tentacle",
                          {{"ambient_c", &tp.ambient_c},
                           {"thermal_tau_s", &tp.thermal_tau_s},
                           {"full_drive_rise_c", &tp.full_drive_rise_c},
                           {"transform_start_c", &tp.transform_start_c},
                           {"transform_finish_c", &tp.transform_finish_c},
                           {"rest_lowering_deg", &tp.rest_lowering_deg},
                           {"lateral_gain_deg", &tp.lateral_gain_deg},
                           {"lowering_gain_deg", &tp.lowering_gain_deg},
                           {"natural_freq_hz", &tp.natural_freq_hz},
                           {"damping_ratio", &tp.damping_ratio},
                           {"sensor_arm_m", &tp.sensor_arm_m},
                           {"accel_noise_counts", &tp.accel_noise_counts},
                           {"ir_counts_per_deg", &tp.ir_counts_per_deg},
                           {"ir_counts_per_deg_s", &tp.ir_counts_per_deg_s},
                           {"max_substep_s", &tp.max_substep_s}});
    if (const char* e = tp.validate()) fail(w + ".physics.tentacle", e);
    auto& ip = s.ir_physics;
    if (p.contains("ir"))
      apply_fields<float>(p["ir"], w + ".physics.ir",
                          {{"half_angle_deg", &ip.half_angle_deg},
                           {"range_m", &ip.range_m},
                           {"baseline_counts", &ip.baseline_counts},
                           {"peak_counts", &ip.peak_counts},
                           {"near_m", &ip.near_m},
                           {"noise_counts", &ip.noise_counts},
                           {"measure_period_s", &ip.measure_period_s}});
    if (const char* e = ip.validate()) fail(w + ".physics.ir", e);
  }
  if (j.contains("safety")) {
    check_keys(j["safety"], w + ".safety",
               {"sma_max_on_s", "sma_min_cooldown_s", "sma_duty_cap", "sma_duty_window_s", "led_duty_cap_pct"});
    auto& sf = s.safety;
    const json& sj = j["safety"];
    if (sj.contains("sma_max_on_s")) sf.sma_max_on_s = numf(sj["sma_max_on_s"], w + ".safety.sma_max_on_s", -1e9, 1e9);
    if (sj.contains("sma_min_cooldown_s"))
      sf.sma_min_cooldown_s = numf(sj["sma_min_cooldown_s"], w + ".safety.sma_min_cooldown_s", -1e9, 1e9);
    if (sj.contains("sma_duty_cap")) sf.sma_duty_cap = numf(sj["sma_duty_cap"], w + ".safety.sma_duty_cap", -1e9, 1e9);
    if (sj.contains("sma_duty_window_s"))
      sf.sma_duty_window_s = numf(sj["sma_duty_window_s"], w + ".safety.sma_duty_window_s", -1e9, 1e9);
    if (sj.contains("led_duty_cap_pct"))
      sf.led_duty_cap_pct = numf(sj["led_duty_cap_pct"], w + ".safety.led_duty_cap_pct", -1e9, 1e9);
    if (const char* e = sf.validate()) fail(w + ".safety." + e, "out of range");
  }
  if (j.contains("occupants")) {
    if (!j["occupants"].is_array()) fail(w + ".occupants", "must be an array");
    size_t i = 0;
    for (const json& o : j["occupants"])
      s.occupants.push_back(occupant(o, w + ".occupants[" + std::to_string(i++) + "]"));
  }
  if (j.contains("bus")) {
    const json& b = j["bus"];
    check_keys(b, w + ".bus", {"enabled", "bitrate", "faults"});
    if (b.contains("enabled")) s.bus_enabled = boolean(b["enabled"], w + ".bus.enabled");
    if (b.contains("bitrate"))
      s.bitrate = static_cast<uint32_t>(integer(b["bitrate"], w + ".bus.bitrate", 10000, 1000000));
    if (b.contains("faults")) {
      const json& f = b["faults"];
      check_keys(f, w + ".bus.faults", {"drop_probability", "bitflip_probability", "error_frame_probability"});
      if (f.contains("drop_probability"))
        s.drop_probability = numf(f["drop_probability"], w + ".bus.faults.drop_probability", 0, 1);
      if (f.contains("bitflip_probability"))
        s.bitflip_probability = numf(f["bitflip_probability"], w + ".bus.faults.bitflip_probability", 0, 1);
      if (f.contains("error_frame_probability"))
        s.error_frame_probability = numf(f["error_frame_probability"], w + ".bus.faults.error_frame_probability", 0, 1);
    }
  }
  if (j.contains("light_events")) {
    if (!j["light_events"].is_array()) fail(w + ".light_events", "must be an array");
    if (s.protocell_physics.linear_response)
      fail(w + ".light_events", "needs the default (lux) light path, not physics.protocell.linear_response");
    size_t i = 0;
    for (const json& ev : j["light_events"]) {
      const std::string ew = w + ".light_events[" + std::to_string(i++) + "]";
      check_keys(ev, ew, {"at_s", "room_lux"});
      if (!ev.contains("at_s") || !ev.contains("room_lux")) fail(ew, "needs at_s and room_lux");
      LightEvent e;
      e.at_s = numf(ev["at_s"], ew + ".at_s", 0, s.duration_s);
      e.room_lux = numf(ev["room_lux"], ew + ".room_lux", 0, 100000);
      if (!s.light_events.empty() && e.at_s < s.light_events.back().at_s)
        fail(ew + ".at_s", "events must be in time order");
      s.light_events.push_back(e);
    }
  }
  if (j.contains("power_cycles")) {
    if (!j["power_cycles"].is_array()) fail(w + ".power_cycles", "must be an array");
    size_t i = 0;
    for (const json& pc : j["power_cycles"]) {
      const std::string pw = w + ".power_cycles[" + std::to_string(i++) + "]";
      check_keys(pc, pw, {"board", "at_s", "off_s", "during_config_write", "cut_after_bytes"});
      PowerCycle c;
      if (!pc.contains("board") || !pc.contains("at_s")) fail(pw, "needs board and at_s");
      c.board = static_cast<uint8_t>(integer(pc["board"], pw + ".board", 1, 126));
      if (!ids.count(c.board)) fail(pw + ".board", "no such board");
      c.at_s = numf(pc["at_s"], pw + ".at_s", 0, 7 * 24 * 3600.0);
      if (pc.contains("off_s")) c.off_s = numf(pc["off_s"], pw + ".off_s", 0.01, 3600);
      if (pc.contains("during_config_write"))
        c.during_config_write = boolean(pc["during_config_write"], pw + ".during_config_write");
      if (pc.contains("cut_after_bytes")) {
        if (!c.during_config_write) fail(pw + ".cut_after_bytes", "only with during_config_write");
        c.cut_after_bytes = static_cast<uint32_t>(integer(pc["cut_after_bytes"], pw + ".cut_after_bytes", 0, 4096));
      }
      s.power_cycles.push_back(c);
    }
  }
  // Engine overrides must produce valid params for every board.
  for (const BoardSpec& b : s.boards) {
    build_params(cbla::EngineParams::protocell_defaults(), s.idle, s.protocell_params, b.protocell_params,
                 w + ".params.protocell");
    build_params(cbla::EngineParams::tentacle_defaults(), s.idle, s.tentacle_params, b.tentacle_params,
                 w + ".params.tentacle");
  }
  return s;
}

}  // namespace cbla::sim
