#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "bus/messages.h"
#include "bus_test_util.h"
#include "cbla/param_ids.h"
#include "cbla/prng.h"

using bus::DecodeStatus;
using bus::Kind;

namespace {

template <typename T>
std::vector<uint8_t> enc(const T& m) {
  uint8_t buf[bus::kMaxTransferPayload];
  size_t len = 0;
  EXPECT_TRUE(bus::encode(m, buf, sizeof(buf), &len));
  return std::vector<uint8_t>(buf, buf + len);
}

// Encode, decode, re-encode: same bytes, and the decoded struct equals the
// original field by field where the test checks it.
template <typename T>
T round_trip(const T& m) {
  const auto bytes = enc(m);
  EXPECT_LE(bytes.size(), bus::kMaxTransferPayload);
  T back;
  std::memset(&back, 0xA5, sizeof(back));  // decode must overwrite everything
  EXPECT_EQ(bus::decode(bytes.data(), bytes.size(), &back), DecodeStatus::kOk);
  EXPECT_EQ(enc(back), bytes);
  return back;
}

cbla_TreeRegion full_leaf() {
  cbla_TreeRegion t = cbla_TreeRegion_init_zero;
  t.dump_id = 65535;
  t.node = 3;
  t.region_index = 30;
  t.region_count = 31;
  t.region_id = 30;
  t.parent = 29;
  t.left = 255;
  t.right = 255;
  t.split_dim = 7;
  t.split_value = -1.0e30f;
  t.exemplar_count = 4096;
  t.mean_error = 1.0e30f;
  t.action_value = -3.5f;
  t.tau1 = 1.0e9f;
  t.is_leaf = true;
  t.coefficients_count = 54;
  for (int i = 0; i < 54; ++i) {
    t.coefficients[i] = -1.0e30f + static_cast<float>(i);
  }
  return t;
}

}  // namespace

TEST(BusMessages, EveryMessageRoundTrips) {
  cbla_IrShare ir = cbla_IrShare_init_zero;
  ir.value = 4095;
  ir.seq = 255;
  EXPECT_EQ(round_trip(ir).value, 4095);
  EXPECT_LE(enc(ir).size(), bus::kFramePayload);

  cbla_Heartbeat hb = cbla_Heartbeat_init_zero;
  hb.uptime_s = 0xFFFFFFFFu;
  hb.engine_mode_count = 4;
  hb.engine_mode[0] = cbla_EngineMode_ENGINE_ACTIVE;
  hb.engine_mode[1] = cbla_EngineMode_ENGINE_IDLE;
  hb.engine_mode[3] = cbla_EngineMode_ENGINE_ACTIVE;
  hb.step_overruns = 1;
  hb.rx_dropped = 2;
  hb.crc_errors = 3;
  hb.toggle_errors = 4;
  hb.timeouts = 5;
  hb.tx_overflow = 6;
  hb.config_version = 7;
  hb.max_step_time_us = 8;
  hb.fault_flags = 1u << 5;
  const auto hb2 = round_trip(hb);
  EXPECT_EQ(hb2.engine_mode_count, 4);
  EXPECT_EQ(hb2.engine_mode[1], cbla_EngineMode_ENGINE_IDLE);
  EXPECT_EQ(hb2.tx_overflow, 6u);

  cbla_StepTelemetry st = cbla_StepTelemetry_init_zero;
  st.node = 3;
  st.step = 0xFFFFFFFFu;
  st.t_ms = 123456789;
  st.s_count = 6;
  st.s_pred_count = 6;
  st.m_count = 2;
  for (int i = 0; i < 6; ++i) {
    st.s[i] = static_cast<float>(i) * 1000.5f;
    st.s_pred[i] = -static_cast<float>(i);
  }
  st.m[0] = 0.25f;
  st.m[1] = 255.0f;
  st.error = 1.5f;
  st.mean_error = 2.5f;
  st.reward = -0.5f;
  st.action_value = 3.0f;
  st.best_action_value = 4.0f;
  st.epsilon = 0.8f;
  st.region = 30;
  st.region_count = 31;
  st.idle = true;
  st.split = true;
  const auto st2 = round_trip(st);
  EXPECT_EQ(st2.s[5], 5002.5f);
  EXPECT_EQ(st2.m_count, 2);
  EXPECT_TRUE(st2.idle);

  cbla_ConfigGet cg = cbla_ConfigGet_init_zero;
  cg.node = 2;
  EXPECT_EQ(round_trip(cg).node, 2);

  cbla_ConfigSet cs = cbla_ConfigSet_init_zero;
  cs.node = 1;
  cs.values_count = 20;
  for (int i = 0; i < 20; ++i) {
    cs.values[i].id = static_cast<uint8_t>(i + 1);
    cs.values[i].value = static_cast<float>(i) * 0.5f;
  }
  const auto cs2 = round_trip(cs);
  EXPECT_EQ(cs2.values_count, 20);
  EXPECT_EQ(cs2.values[19].id, cbla_ParamId_PARAM_RIDGE);
  EXPECT_EQ(cs2.values[19].value, 9.5f);

  cbla_TelemetryRate tr = cbla_TelemetryRate_init_zero;
  tr.node = bus::kWholeBoard;
  tr.decimation = 65535;
  EXPECT_EQ(round_trip(tr).decimation, 65535);

  cbla_ConfigReply cr = cbla_ConfigReply_init_zero;
  cr.node = 3;
  cr.accepted = false;
  cr.reason = cbla_ReasonCode_REASON_STORAGE_ERROR;
  cr.param = cbla_ParamId_PARAM_IDLE_WINDOW;
  std::memset(cr.reason_text, 'x', 48);
  cr.reason_text[48] = '\0';
  cr.config_version = 99;
  cr.values_count = 20;
  for (int i = 0; i < 20; ++i) {
    cr.values[i].id = static_cast<uint8_t>(20 - i);
    cr.values[i].value = -1.0e6f;
  }
  cr.telemetry_decimation = 7;
  const auto cr2 = round_trip(cr);
  EXPECT_EQ(std::strlen(cr2.reason_text), 48u);
  EXPECT_EQ(cr2.values[0].id, cbla_ParamId_PARAM_RIDGE);
  EXPECT_LE(enc(cr).size(), static_cast<size_t>(cbla_ConfigReply_size));

  cbla_TreeRequest rq = cbla_TreeRequest_init_zero;
  rq.node = 1;
  EXPECT_EQ(round_trip(rq).node, 1);

  const cbla_TreeRegion leaf = full_leaf();
  const auto leaf2 = round_trip(leaf);
  EXPECT_EQ(leaf2.coefficients_count, 54);
  EXPECT_EQ(leaf2.coefficients[53], leaf.coefficients[53]);
  // The biggest leaf of the biggest node fits one transfer, with room to spare.
  EXPECT_LE(enc(leaf).size(), 300u);

  cbla_FaultReport fr = cbla_FaultReport_init_zero;
  fr.node = bus::kWholeBoard;
  fr.code = cbla_FaultCode_FAULT_WATCHDOG_RESET;
  fr.detail = 0xFFFFFFFFu;
  EXPECT_EQ(round_trip(fr).code, cbla_FaultCode_FAULT_WATCHDOG_RESET);
}

TEST(BusMessages, EncodeRefusesOutOfContractValues) {
  uint8_t buf[bus::kMaxTransferPayload];
  size_t len = 99;
  cbla_IrShare ir = cbla_IrShare_init_zero;
  ir.value = 4096;
  EXPECT_FALSE(bus::encode(ir, buf, sizeof(buf), &len));
  EXPECT_EQ(len, 0u);

  cbla_StepTelemetry st = cbla_StepTelemetry_init_zero;
  st.node = 4;
  EXPECT_FALSE(bus::encode(st, buf, sizeof(buf), &len));
  st.node = 0;
  st.s_count = 7;  // above the array: never read past it
  EXPECT_FALSE(bus::encode(st, buf, sizeof(buf), &len));
  st.s_count = 2;
  st.s_pred_count = 1;
  EXPECT_FALSE(bus::encode(st, buf, sizeof(buf), &len));
  st.s_pred_count = 2;
  st.region = 31;
  EXPECT_FALSE(bus::encode(st, buf, sizeof(buf), &len));
  st.region = 0;
  EXPECT_TRUE(bus::encode(st, buf, sizeof(buf), &len));

  cbla_ConfigReply cr = cbla_ConfigReply_init_zero;
  cr.accepted = false;  // reason OK but not accepted
  EXPECT_FALSE(bus::encode(cr, buf, sizeof(buf), &len));
  cr.accepted = true;
  cr.values_count = 1;
  cr.values[0].id = static_cast<uint8_t>(cbla::kParamCount + 1U);  // no such ParamId
  EXPECT_FALSE(bus::encode(cr, buf, sizeof(buf), &len));
  cr.values[0].id = cbla_ParamId_PARAM_RIDGE;
  std::memset(cr.reason_text, 'y', sizeof(cr.reason_text));  // unterminated
  EXPECT_FALSE(bus::encode(cr, buf, sizeof(buf), &len));
  cr.reason_text[0] = '\0';
  cr.reason = static_cast<uint8_t>(_cbla_ReasonCode_MAX) + 1U;  // not a ReasonCode
  cr.accepted = false;
  EXPECT_FALSE(bus::encode(cr, buf, sizeof(buf), &len));

  cbla_TreeRegion t = full_leaf();
  t.left = 3;  // a leaf with a child
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));
  t = full_leaf();
  t.is_leaf = false;  // inner region without children and with coefficients
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));
  t.left = 1;
  t.right = 2;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len)) << "coefficients on an inner region";
  t.coefficients_count = 0;
  EXPECT_TRUE(bus::encode(t, buf, sizeof(buf), &len));
  t.split_dim = 8;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));
  t.split_dim = 0;
  t.right = 1;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len)) << "same child twice";
  t = full_leaf();
  t.region_index = 31;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));
  t = full_leaf();
  t.parent = t.region_id;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));
  t = full_leaf();
  t.region_count = 0;
  EXPECT_FALSE(bus::encode(t, buf, sizeof(buf), &len));

  cbla_FaultReport fr = cbla_FaultReport_init_zero;
  fr.code = cbla_FaultCode_FAULT_NONE;
  EXPECT_FALSE(bus::encode(fr, buf, sizeof(buf), &len));
  fr.code = cbla_FaultCode_FAULT_BUS_OFF;
  fr.node = 4;
  EXPECT_FALSE(bus::encode(fr, buf, sizeof(buf), &len));

  cbla_Heartbeat hb = cbla_Heartbeat_init_zero;
  hb.engine_mode_count = 1;
  hb.engine_mode[0] = 3;
  EXPECT_FALSE(bus::encode(hb, buf, sizeof(buf), &len));

  // Too small a buffer (the message needs 2 bytes).
  ir.value = 100;
  EXPECT_FALSE(bus::encode(ir, buf, 1, &len));
  EXPECT_FALSE(bus::encode(ir, nullptr, 8, &len));
  EXPECT_FALSE(bus::encode(ir, buf, 8, nullptr));
}

TEST(BusMessages, DecodeSeparatesUndecodableFromOutOfRange) {
  cbla_IrShare ir;
  // value = 5000 (varint 88 27): protobuf-valid, but above 12 bits.
  const uint8_t too_big[] = {0x08, 0x88, 0x27};
  EXPECT_EQ(bus::decode(too_big, sizeof(too_big), &ir), DecodeStatus::kOutOfRange);
  // value = 70000 overflows the uint16_t (int_size IS_16): nanopb refuses.
  const uint8_t overflow[] = {0x08, 0xF0, 0xA2, 0x04};
  EXPECT_EQ(bus::decode(overflow, sizeof(overflow), &ir), DecodeStatus::kUndecodable);
  const uint8_t truncated[] = {0x08, 0x88};
  EXPECT_EQ(bus::decode(truncated, sizeof(truncated), &ir), DecodeStatus::kUndecodable);
  const uint8_t wire_type7[] = {0x0F, 0x00};
  EXPECT_EQ(bus::decode(wire_type7, sizeof(wire_type7), &ir), DecodeStatus::kUndecodable);
  EXPECT_EQ(bus::decode(nullptr, 0, &ir), DecodeStatus::kOk);  // all defaults
  EXPECT_EQ(bus::decode(nullptr, 3, &ir), DecodeStatus::kUndecodable);
  // Unknown fields are skipped (forward compatibility).
  const uint8_t unknown[] = {0x08, 0x05, 0xF8, 0x01, 0x07};
  ASSERT_EQ(bus::decode(unknown, sizeof(unknown), &ir), DecodeStatus::kOk);
  EXPECT_EQ(ir.value, 5);

  // Five engine modes where the bound is four: nanopb's array check.
  cbla_Heartbeat hb;
  const uint8_t five_modes[] = {0x12, 0x05, 1, 1, 1, 1, 1};
  EXPECT_EQ(bus::decode(five_modes, sizeof(five_modes), &hb), DecodeStatus::kUndecodable);
  const uint8_t four_modes[] = {0x12, 0x04, 1, 2, 0, 1};
  ASSERT_EQ(bus::decode(four_modes, sizeof(four_modes), &hb), DecodeStatus::kOk);
  EXPECT_EQ(hb.engine_mode_count, 4);

  // reason_text of 49 bytes > max_length 48.
  std::vector<uint8_t> long_text = {0x2A, 49};
  long_text.insert(long_text.end(), 49, 'a');
  cbla_ConfigReply cr;
  EXPECT_EQ(bus::decode(long_text.data(), long_text.size(), &cr), DecodeStatus::kUndecodable);
  // Invalid UTF-8 is refused, as Google's runtime on the host does.
  const uint8_t bad_utf8[] = {0x10, 0x01, 0x2A, 0x02, 0xC3, 0x28};
  EXPECT_EQ(bus::decode(bad_utf8, sizeof(bad_utf8), &cr), DecodeStatus::kUndecodable);
}

TEST(BusMessages, DecodeMessageAndTransferCountFailures) {
  bus::RxSlot slots[1];
  bus::Reassembler rx;
  ASSERT_TRUE(rx.init(slots, 1, bus::RxConfig{}));
  const bus::RxCounters& counters = rx.counters();
  bus::Message m;
  const uint8_t ir_bytes[] = {0x08, 0x05, 0x10, 0x01};
  bus::RxTransfer t;
  t.id.kind = Kind::kIrShare;
  t.payload = ir_bytes;
  t.size = sizeof(ir_bytes);
  ASSERT_TRUE(bus::decode_transfer(t, &m, &rx));
  EXPECT_EQ(m.kind, Kind::kIrShare);
  EXPECT_EQ(m.ir_share.seq, 1);
  // The same bytes as a FaultReport: code 1... node 5 is out of range.
  t.id.kind = Kind::kFaultReport;
  EXPECT_FALSE(bus::decode_transfer(t, &m, &rx));
  EXPECT_EQ(counters.range_errors, 1u);
  const uint8_t junk[] = {0xFF, 0xFF, 0xFF};
  t.payload = junk;
  t.size = sizeof(junk);
  EXPECT_FALSE(bus::decode_transfer(t, &m, &rx));
  EXPECT_EQ(counters.decode_errors, 1u);
  EXPECT_EQ(counters.dropped(), 2u);
  EXPECT_EQ(bus::decode_message(Kind::kIrShare, ir_bytes, sizeof(ir_bytes), nullptr), DecodeStatus::kUndecodable);
}

TEST(BusMessages, SendEncodesAndQueuesOneTransfer) {
  bus::CanFrame storage[16];
  bus::TxQueue q;
  ASSERT_TRUE(q.init(storage, 16));
  bus::Sender s;
  ASSERT_TRUE(s.init(&q, 12));
  cbla_StepTelemetry st = cbla_StepTelemetry_init_zero;
  st.node = 1;
  st.step = 5;
  st.s_count = 2;
  st.s[0] = 1.0f;
  st.s[1] = 2.0f;
  ASSERT_TRUE(bus::send(s, 0, st));
  EXPECT_EQ(q.size(), bus::frames_for_payload(static_cast<uint16_t>(enc(st).size())));
  st.node = 9;
  EXPECT_FALSE(bus::send(s, 0, st));
  EXPECT_EQ(q.counters().invalid, 1u);
  // Loop back through a reassembler.
  bus::RxSlot slots[1];
  bus::Reassembler rx;
  bus::RxConfig cfg;
  cfg.local_node_id = 1;
  ASSERT_TRUE(rx.init(slots, 1, cfg));
  bus::RxTransfer t;
  bool got = false;
  while (const bus::CanFrame* f = q.peek()) {
    got = rx.push(*f, 0, &t) || got;
    q.pop();
  }
  ASSERT_TRUE(got);
  bus::Message m;
  ASSERT_TRUE(bus::decode_transfer(t, &m, &rx));
  EXPECT_EQ(m.kind, Kind::kStepTelemetry);
  EXPECT_EQ(t.id.source, 12);
  EXPECT_EQ(m.step_telemetry.s[1], 2.0f);
}

TEST(BusMessages, RandomBytesNeverBreakDecode) {
  // Cheap in-tree complement to the fuzz target: every kind, random input.
  cbla::Prng prng(7);
  uint8_t buf[bus::kMaxTransferPayload];
  for (int i = 0; i < 20000; ++i) {
    const size_t n = prng.below(64);
    for (size_t k = 0; k < n; ++k) {
      buf[k] = static_cast<uint8_t>(prng.next_u32());
    }
    bus::Message m;
    const Kind kind = static_cast<Kind>(prng.below(bus::kKindCount));
    if (bus::decode_message(kind, buf, n, &m) == DecodeStatus::kOk) {
      // Whatever decodes cleanly must encode again.
      uint8_t out[bus::kMaxTransferPayload];
      size_t len = 0;
      bool ok = false;
      switch (kind) {
        case Kind::kIrShare: ok = bus::encode(m.ir_share, out, sizeof(out), &len); break;
        case Kind::kFaultReport: ok = bus::encode(m.fault_report, out, sizeof(out), &len); break;
        case Kind::kConfigSet: ok = bus::encode(m.config_set, out, sizeof(out), &len); break;
        case Kind::kConfigGet: ok = bus::encode(m.config_get, out, sizeof(out), &len); break;
        case Kind::kTelemetryRate: ok = bus::encode(m.telemetry_rate, out, sizeof(out), &len); break;
        case Kind::kConfigReply: ok = bus::encode(m.config_reply, out, sizeof(out), &len); break;
        case Kind::kHeartbeat: ok = bus::encode(m.heartbeat, out, sizeof(out), &len); break;
        case Kind::kTreeRequest: ok = bus::encode(m.tree_request, out, sizeof(out), &len); break;
        case Kind::kStepTelemetry: ok = bus::encode(m.step_telemetry, out, sizeof(out), &len); break;
        case Kind::kTreeRegion: ok = bus::encode(m.tree_region, out, sizeof(out), &len); break;
        case Kind::kInstallationGet: ok = bus::encode(m.installation_get, out, sizeof(out), &len); break;
        case Kind::kInstallationSet: ok = bus::encode(m.installation_set, out, sizeof(out), &len); break;
        case Kind::kInstallationReply: ok = bus::encode(m.installation_reply, out, sizeof(out), &len); break;
        case Kind::kActivityShare: ok = bus::encode(m.activity_share, out, sizeof(out), &len); break;
      }
      EXPECT_TRUE(ok) << int(kind);
    }
  }
}
