// The shared vectors of proto/vectors/*.vec (format: host/cbla/bus/vectors.py):
// nanopb must encode the listed fields to exactly the listed payload, the TX
// queue must cut it into exactly the listed frames, and the reassembler must
// rebuild and decode it. The host suite checks the same files with Google's
// protobuf runtime, so the two implementations agree byte for byte.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "bus/messages.h"
#include "bus/transfer.h"
#include "vector_text.h"

namespace {

struct Vector {
  std::string file;
  std::string message;
  int source = 0;
  int destination = 0;
  int priority = -1;
  int transfer_id = 0;
  std::map<std::string, std::vector<std::string>> fields;
  bool has_payload = false;
  std::vector<uint8_t> payload;
  std::vector<bus::CanFrame> frames;
};

std::vector<uint8_t> from_hex(const std::string& hex) {
  std::vector<uint8_t> out;
  EXPECT_TRUE(vector_text::parse_hex(hex, bus::kMaxTransferPayload, &out)) << "not hex: " << hex;
  return out;
}

Vector parse(const std::filesystem::path& path) {
  Vector v;
  v.file = path.filename().string();
  std::ifstream in(path);
  std::string raw;
  while (std::getline(in, raw)) {
    std::istringstream ls(vector_text::strip_comment(raw));
    std::string word;
    if (!(ls >> word)) {
      continue;
    }
    if (word == "message") {
      ls >> v.message;
    } else if (word == "source") {
      ls >> v.source;
    } else if (word == "destination") {
      ls >> v.destination;
    } else if (word == "priority") {
      ls >> v.priority;
    } else if (word == "transfer_id") {
      ls >> v.transfer_id;
    } else if (word == "field") {
      std::string name;
      ls >> name;
      std::string rest;
      std::getline(ls, rest);
      std::vector<std::string> values;
      const size_t q1 = rest.find('"');
      if (q1 != std::string::npos) {
        const size_t q2 = rest.rfind('"');
        values.push_back(rest.substr(q1 + 1, q2 - q1 - 1));
      } else {
        std::istringstream vs(rest);
        std::string tok;
        while (vs >> tok) {
          values.push_back(tok);
        }
      }
      v.fields[name] = values;
    } else if (word == "payload") {
      std::string hex;
      ls >> hex;
      v.payload = from_hex(hex);
      v.has_payload = true;
    } else if (word == "frame") {
      std::string id, data;
      ls >> id >> data;
      bus::CanFrame f;
      f.id = static_cast<uint32_t>(std::stoul(id, nullptr, 16));
      const std::vector<uint8_t> bytes = from_hex(data);
      EXPECT_LE(bytes.size(), 8u) << v.file;
      f.len = static_cast<uint8_t>(std::min<size_t>(bytes.size(), 8));
      std::copy_n(bytes.begin(), f.len, f.data);
      v.frames.push_back(f);
    } else {
      ADD_FAILURE() << v.file << ": unknown statement " << word;
    }
  }
  return v;
}

// Reads the field lines into nanopb structs; every line must be consumed.
class Fields {
 public:
  explicit Fields(const Vector& v) : v_(v) {}
  ~Fields() {
    for (const auto& kv : v_.fields) {
      EXPECT_TRUE(used_.count(kv.first)) << v_.file << ": field " << kv.first << " not used by the C++ reader";
    }
  }
  const std::vector<std::string>* get(const std::string& name) {
    used_.insert(name);
    auto it = v_.fields.find(name);
    return it == v_.fields.end() ? nullptr : &it->second;
  }
  uint32_t u(const std::string& name, uint32_t max = 0xFFFFFFFFu) {
    const auto* vals = get(name);
    if (vals == nullptr) {
      return 0;
    }
    EXPECT_EQ(vals->size(), 1u) << name;
    const unsigned long long x = std::stoull(vals->at(0), nullptr, 0);
    EXPECT_LE(x, max) << v_.file << ": " << name;
    return static_cast<uint32_t>(x);
  }
  uint8_t u8(const std::string& name) { return static_cast<uint8_t>(u(name, 0xFF)); }
  uint16_t u16(const std::string& name) { return static_cast<uint16_t>(u(name, 0xFFFF)); }
  float f(const std::string& name) {
    const auto* vals = get(name);
    return vals == nullptr ? 0.0f : std::strtof(vals->at(0).c_str(), nullptr);
  }
  bool b(const std::string& name) {
    const auto* vals = get(name);
    if (vals == nullptr) {
      return false;
    }
    EXPECT_TRUE(vals->at(0) == "true" || vals->at(0) == "false") << name;
    return vals->at(0) == "true";
  }
  // A repeated field: each value parsed by `parse`, at most N of them.
  template <typename T, size_t N, typename Parse>
  pb_size_t repeated(const std::string& name, T (&out)[N], Parse parse) {
    const auto* vals = get(name);
    if (vals == nullptr) {
      return 0;
    }
    EXPECT_LE(vals->size(), N) << name;
    const size_t n = std::min(vals->size(), N);
    for (size_t i = 0; i < n; ++i) {
      out[i] = parse(vals->at(i));
    }
    return static_cast<pb_size_t>(n);
  }
  template <size_t N>
  pb_size_t floats(const std::string& name, float (&out)[N]) {
    return repeated(name, out, [](const std::string& v) { return std::strtof(v.c_str(), nullptr); });
  }
  template <typename E, size_t N>
  pb_size_t enums(const std::string& name, E (&out)[N]) {
    return repeated(name, out, [](const std::string& v) { return static_cast<E>(std::stoi(v)); });
  }
  template <size_t N>
  pb_size_t params(const std::string& name, cbla_ParamValue (&out)[N]) {
    return repeated(name, out, [](const std::string& pair) {
      const size_t colon = pair.find(':');
      EXPECT_NE(colon, std::string::npos) << pair;
      cbla_ParamValue p = cbla_ParamValue_init_zero;
      p.id = static_cast<uint8_t>(std::stoi(pair.substr(0, colon)));
      p.value = std::strtof(pair.substr(colon + 1).c_str(), nullptr);
      return p;
    });
  }
  template <size_t N>
  void str(const std::string& name, char (&out)[N]) {
    const auto* vals = get(name);
    std::memset(out, 0, N);
    if (vals != nullptr) {
      EXPECT_LT(vals->at(0).size(), N) << name;
      std::strncpy(out, vals->at(0).c_str(), N - 1);
    }
  }

 private:
  const Vector& v_;
  std::set<std::string> used_;
};

// Fills the message named in the vector; false for an unknown name.
bool fill(const Vector& v, bus::Message* m) {
  Fields r(v);
  std::memset(m, 0, sizeof(*m));
  if (v.message == "IrShare") {
    m->kind = bus::Kind::kIrShare;
    m->ir_share.value = r.u16("value");
    m->ir_share.seq = r.u8("seq");
  } else if (v.message == "ActivityShare") {
    m->kind = bus::Kind::kActivityShare;
    m->activity_share.value = r.u8("value");
    m->activity_share.seq = r.u8("seq");
  } else if (v.message == "Heartbeat") {
    m->kind = bus::Kind::kHeartbeat;
    auto& h = m->heartbeat;
    h.uptime_s = r.u("uptime_s");
    h.engine_mode_count = r.enums("engine_mode", h.engine_mode);
    h.step_overruns = r.u("step_overruns");
    h.rx_dropped = r.u("rx_dropped");
    h.crc_errors = r.u("crc_errors");
    h.toggle_errors = r.u("toggle_errors");
    h.timeouts = r.u("timeouts");
    h.tx_overflow = r.u("tx_overflow");
    h.config_version = r.u("config_version");
    h.max_step_time_us = r.u("max_step_time_us");
    h.can_tx_error_count = r.u("can_tx_error_count");
    h.can_rx_error_count = r.u("can_rx_error_count");
    h.store_writes = r.u("store_writes");
    h.ir_shares_missed = r.u("ir_shares_missed");
    h.can_tx_aborted = r.u("can_tx_aborted");
    h.can_bus_off_events = r.u("can_bus_off_events");
    h.can_rx_lost = r.u("can_rx_lost");
    h.fault_flags = r.u("fault_flags");
  } else if (v.message == "StepTelemetry") {
    m->kind = bus::Kind::kStepTelemetry;
    auto& s = m->step_telemetry;
    s.node = r.u8("node");
    s.step = r.u("step");
    s.t_ms = r.u("t_ms");
    s.s_count = r.floats("s", s.s);
    s.m_count = r.floats("m", s.m);
    s.s_pred_count = r.floats("s_pred", s.s_pred);
    s.error = r.f("error");
    s.mean_error = r.f("mean_error");
    s.reward = r.f("reward");
    s.action_value = r.f("action_value");
    s.best_action_value = r.f("best_action_value");
    s.epsilon = r.f("epsilon");
    s.region = r.u8("region");
    s.region_count = r.u8("region_count");
    s.idle = r.b("idle");
    s.split = r.b("split");
  } else if (v.message == "ConfigGet") {
    m->kind = bus::Kind::kConfigGet;
    m->config_get.node = r.u8("node");
  } else if (v.message == "ConfigSet") {
    m->kind = bus::Kind::kConfigSet;
    m->config_set.node = r.u8("node");
    m->config_set.values_count = r.params("values", m->config_set.values);
  } else if (v.message == "TelemetryRate") {
    m->kind = bus::Kind::kTelemetryRate;
    m->telemetry_rate.node = r.u8("node");
    m->telemetry_rate.decimation = r.u16("decimation");
  } else if (v.message == "ConfigReply") {
    m->kind = bus::Kind::kConfigReply;
    auto& c = m->config_reply;
    c.node = r.u8("node");
    c.accepted = r.b("accepted");
    c.reason = r.u8("reason");
    c.param = r.u8("param");
    r.str("reason_text", c.reason_text);
    c.config_version = r.u("config_version");
    c.values_count = r.params("values", c.values);
    c.telemetry_decimation = r.u16("telemetry_decimation");
  } else if (v.message == "TreeRequest") {
    m->kind = bus::Kind::kTreeRequest;
    m->tree_request.node = r.u8("node");
  } else if (v.message == "TreeRegion") {
    m->kind = bus::Kind::kTreeRegion;
    auto& t = m->tree_region;
    t.dump_id = r.u16("dump_id");
    t.node = r.u8("node");
    t.region_index = r.u8("region_index");
    t.region_count = r.u8("region_count");
    t.region_id = r.u8("region_id");
    t.parent = r.u8("parent");
    t.left = r.u8("left");
    t.right = r.u8("right");
    t.split_dim = r.u8("split_dim");
    t.split_value = r.f("split_value");
    t.exemplar_count = r.u16("exemplar_count");
    t.mean_error = r.f("mean_error");
    t.action_value = r.f("action_value");
    t.tau1 = r.f("tau1");
    t.coefficients_count = r.floats("coefficients", t.coefficients);
    t.is_leaf = r.b("is_leaf");
  } else if (v.message == "InstallationGet") {
    m->kind = bus::Kind::kInstallationGet;
  } else if (v.message == "InstallationSet") {
    m->kind = bus::Kind::kInstallationSet;
    auto& i = m->installation_set;
    i.board_id = r.u8("board_id");
    i.protocell = r.b("protocell");
    i.tentacles = r.u8("tentacles");
    i.neighbours_count = r.enums("neighbours", i.neighbours);
    i.seed = r.u("seed");
    r.str("name", i.name);
    i.confirm = r.u("confirm");
  } else if (v.message == "InstallationReply") {
    m->kind = bus::Kind::kInstallationReply;
    auto& i = m->installation_reply;
    i.accepted = r.b("accepted");
    i.reason = r.u8("reason");
    r.str("reason_text", i.reason_text);
    i.board_id = r.u8("board_id");
    i.protocell = r.b("protocell");
    i.tentacles = r.u8("tentacles");
    i.neighbours_count = r.enums("neighbours", i.neighbours);
    i.seed = r.u("seed");
    r.str("name", i.name);
    i.restart_needed = r.b("restart_needed");
    i.confirm_token = r.u("confirm_token");
  } else if (v.message == "FaultReport") {
    m->kind = bus::Kind::kFaultReport;
    m->fault_report.node = r.u8("node");
    m->fault_report.code = r.u8("code");
    m->fault_report.detail = r.u("detail");
  } else {
    return false;
  }
  return true;
}

std::vector<Vector> load_vectors() {
  std::vector<std::filesystem::path> paths;
  for (const auto& e : std::filesystem::directory_iterator(std::filesystem::path(CBLA_SOURCE_DIR) / "proto/vectors")) {
    if (e.path().extension() == ".vec") {
      paths.push_back(e.path());
    }
  }
  std::sort(paths.begin(), paths.end());
  std::vector<Vector> out;
  for (const auto& p : paths) {
    out.push_back(parse(p));
  }
  return out;
}

std::string hex(const uint8_t* p, size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4];
    s += d[p[i] & 15];
  }
  return s;
}

TEST(BusVectors, CoverTheRequiredMessages) {
  const auto vs = load_vectors();
  std::set<std::string> names;
  size_t multi = 0;
  for (const auto& v : vs) {
    names.insert(v.message);
    multi += v.frames.size() > 1 ? 1 : 0;
  }
  for (const char* required : {"IrShare", "StepTelemetry", "TreeRegion", "ConfigSet", "ConfigReply", "Heartbeat"}) {
    EXPECT_TRUE(names.count(required)) << required;
  }
  EXPECT_GE(vs.size(), 10u);
  EXPECT_GE(multi, 4u);
}

TEST(BusVectors, NanopbEncodesTheListedPayloadAndFrames) {
  for (const auto& v : load_vectors()) {
    SCOPED_TRACE(v.file);
    bus::Message m;
    ASSERT_TRUE(fill(v, &m)) << "unknown message " << v.message;
    ASSERT_TRUE(v.has_payload);
    uint8_t buf[bus::kMaxTransferPayload];
    size_t len = 0;
    ASSERT_TRUE(bus::encode_message(m, buf, sizeof(buf), &len));
    EXPECT_EQ(hex(buf, len), hex(v.payload.data(), v.payload.size()));

    bus::CanId id;
    id.kind = m.kind;
    id.priority = v.priority >= 0 ? static_cast<uint8_t>(v.priority) : bus::default_priority(m.kind);
    id.source = static_cast<uint8_t>(v.source);
    id.destination = static_cast<uint8_t>(v.destination);
    uint32_t raw = 0;
    ASSERT_TRUE(bus::make_id(id, &raw));
    bus::CanFrame storage[bus::kMaxTransferFrames];
    bus::TxQueue q;
    ASSERT_TRUE(q.init(storage, bus::kMaxTransferFrames));
    ASSERT_TRUE(q.push_transfer(raw, static_cast<uint8_t>(v.transfer_id), buf, static_cast<uint16_t>(len)));
    ASSERT_EQ(q.size(), v.frames.size());
    EXPECT_EQ(bus::frames_for_payload(static_cast<uint16_t>(len)), v.frames.size());
    for (const auto& want : v.frames) {
      const bus::CanFrame* got = q.peek();
      ASSERT_NE(got, nullptr);
      EXPECT_EQ(got->id, want.id);
      EXPECT_EQ(hex(got->data, got->len), hex(want.data, want.len));
      q.pop();
    }
  }
}

TEST(BusVectors, ListedFramesReassembleAndDecode) {
  for (const auto& v : load_vectors()) {
    SCOPED_TRACE(v.file);
    bus::RxSlot slots[2];
    bus::Reassembler rx;
    bus::RxConfig cfg;
    cfg.local_node_id = static_cast<uint8_t>(v.destination);
    ASSERT_TRUE(rx.init(slots, 2, cfg));
    bus::RxTransfer t;
    int completed = 0;
    for (size_t i = 0; i < v.frames.size(); ++i) {
      if (rx.push(v.frames[i], static_cast<uint32_t>(i), &t)) {
        ++completed;
        EXPECT_EQ(i + 1, v.frames.size()) << "completes on the last frame";
      }
    }
    ASSERT_EQ(completed, 1);
    EXPECT_EQ(rx.counters().dropped(), 0u);
    EXPECT_EQ(t.id.source, v.source);
    EXPECT_EQ(t.id.destination, v.destination);
    EXPECT_EQ(t.transfer_id, v.transfer_id);
    EXPECT_EQ(hex(t.payload, t.size), hex(v.payload.data(), v.payload.size()));

    bus::Message decoded;
    ASSERT_TRUE(bus::decode_transfer(t, &decoded, &rx));
    bus::Message filled;
    ASSERT_TRUE(fill(v, &filled));
    EXPECT_EQ(decoded.kind, filled.kind);
    // Decoded and listed fields agree when they encode to the same bytes
    // (every field takes part in the encoding, floats bit-exactly).
    uint8_t a[bus::kMaxTransferPayload], b[bus::kMaxTransferPayload];
    size_t la = 0, lb = 0;
    ASSERT_TRUE(bus::encode_message(decoded, a, sizeof(a), &la));
    ASSERT_TRUE(bus::encode_message(filled, b, sizeof(b), &lb));
    EXPECT_EQ(hex(a, la), hex(b, lb));
  }
}

TEST(BusVectors, IrShareIsOneFrameAndOutranksEveryOtherVector) {
  uint32_t max_ir = 0, min_other = 0xFFFFFFFFu;
  for (const auto& v : load_vectors()) {
    for (const auto& f : v.frames) {
      if (v.message == "IrShare") {
        EXPECT_EQ(v.frames.size(), 1u);
        max_ir = std::max(max_ir, f.id);
      } else {
        min_other = std::min(min_other, f.id);
      }
    }
  }
  EXPECT_LT(max_ir, min_other);
}

}  // namespace
