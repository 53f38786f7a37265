#include "bus/messages.h"

#include <cstring>

#include "cbla/limits.h"
#include "cbla/param_ids.h"
#include "pb_decode.h"
#include "pb_encode.h"

namespace bus {

// --- nanopb's code and the generated tables come from the same schema; the
// engine's capacities must match the schema's bounds.
static_assert(static_cast<int>(_cbla_MessageKind_MAX) + 1 == kKindCount, "one kind per message");
static_assert(static_cast<int>(_cbla_ParamId_MAX) == cbla::kParamCount, "every engine parameter is addressable");
static_assert(sizeof(cbla_ConfigSet{}.values) / sizeof(cbla_ParamValue) == cbla::kParamCount, "a set can carry all");
static_assert(sizeof(cbla_ConfigReply{}.values) / sizeof(cbla_ParamValue) == cbla::kParamCount, "a reply carries all");

static_assert(kRegionLimit == cbla::kMaxRegions && kNoRegionId == cbla::kNoRegion, "region ids");
static_assert(kInputLimit == cbla::kMaxInputs, "split dims");
static_assert(sizeof(cbla_StepTelemetry{}.s) / sizeof(float) == cbla::kMaxSensors, "S");
static_assert(sizeof(cbla_StepTelemetry{}.s_pred) / sizeof(float) == cbla::kMaxSensors, "S'");
static_assert(sizeof(cbla_StepTelemetry{}.m) / sizeof(float) == cbla::kMaxMotors, "M");
static_assert(sizeof(cbla_TreeRegion{}.coefficients) / sizeof(float) == cbla::kMaxSensors * cbla::kMaxFeatures,
              "a leaf of the biggest node fits one TreeRegion");
static_assert(sizeof(cbla_Heartbeat{}.engine_mode) == kMaxNodesPerBoard, "one uint8_t mode per node");

// --- Every message fits one transfer, IrShare fits one frame.
static_assert(cbla_IrShare_size <= kFramePayload, "IrShare must be a single-frame transfer");
static_assert(cbla_ActivityShare_size <= kFramePayload, "ActivityShare must be a single-frame transfer");
static_assert(cbla_Heartbeat_size <= kMaxTransferPayload, "size");
static_assert(cbla_StepTelemetry_size <= kMaxTransferPayload, "size");
static_assert(cbla_ConfigGet_size <= kMaxTransferPayload, "size");
static_assert(cbla_ConfigSet_size <= kMaxTransferPayload, "size");
static_assert(cbla_TelemetryRate_size <= kMaxTransferPayload, "size");
static_assert(cbla_ConfigReply_size <= kMaxTransferPayload, "size");
static_assert(cbla_TreeRequest_size <= kMaxTransferPayload, "size");
static_assert(cbla_TreeRegion_size <= kMaxTransferPayload, "size");
static_assert(cbla_FaultReport_size <= kMaxTransferPayload, "size");
static_assert(cbla_InstallationSet_size <= kMaxTransferPayload, "size");
static_assert(cbla_InstallationReply_size <= kMaxTransferPayload, "size");
static_assert(sizeof(cbla_InstallationSet{}.neighbours) == kMaxNeighbours &&
                  sizeof(cbla_InstallationReply{}.neighbours) == kMaxNeighbours,
              "one uint8_t id per neighbour");

// Enum-valued fields are plain integers in the structs (see cbla.proto), so
// any received value can be read without undefined behaviour.
static_assert(sizeof(cbla_ParamValue{}.id) == 1U && sizeof(cbla_FaultReport{}.code) == 1U, "uint8_t enums");

namespace {

template <typename T, size_t N>
constexpr size_t capacity_of(const T (&)[N]) {
  return N;
}

bool region_id_ok(uint8_t id) { return id < kRegionLimit; }
bool region_link_ok(uint8_t id) { return id < kRegionLimit || id == kNoRegionId; }
bool param_id_ok(uint8_t id) { return id >= 1U && id <= kParamIdMax; }

template <typename T>
bool encode_with(const pb_msgdesc_t* fields, const T& m, uint8_t* buf, size_t cap, size_t* len) {
  if (len == nullptr) {
    return false;
  }
  *len = 0U;
  if (buf == nullptr || !valid(m)) {
    return false;
  }
  pb_ostream_t os = pb_ostream_from_buffer(buf, cap);
  if (!pb_encode(&os, fields, &m)) {
    return false;
  }
  *len = os.bytes_written;
  return true;
}

template <typename T>
DecodeStatus decode_with(const pb_msgdesc_t* fields, const uint8_t* buf, size_t len, T* m) {
  static const uint8_t kEmpty[1] = {0U};
  if (m == nullptr || (buf == nullptr && len != 0U)) {
    return DecodeStatus::kUndecodable;
  }
  pb_istream_t is = pb_istream_from_buffer(buf != nullptr ? buf : kEmpty, len);
  if (!pb_decode(&is, fields, m)) {
    return DecodeStatus::kUndecodable;
  }
  return valid(*m) ? DecodeStatus::kOk : DecodeStatus::kOutOfRange;
}

}  // namespace

// ------------------------------------------------------------- validation

bool valid(const cbla_IrShare& m) { return m.value <= kIrMaxValue; }

// value and seq are uint8_t (cbla.options): nanopb refuses anything above 255.
bool valid(const cbla_ActivityShare&) { return true; }

bool valid(const cbla_Heartbeat& m) {
  if (m.engine_mode_count > capacity_of(m.engine_mode)) {
    return false;
  }
  for (pb_size_t i = 0U; i < m.engine_mode_count; ++i) {
    if (m.engine_mode[i] > static_cast<uint8_t>(_cbla_EngineMode_MAX)) {
      return false;
    }
  }
  return true;
}

bool valid(const cbla_StepTelemetry& m) {
  return m.node < kMaxNodesPerBoard && m.s_count <= capacity_of(m.s) && m.m_count <= capacity_of(m.m) &&
         m.s_pred_count <= capacity_of(m.s_pred) && (m.s_pred_count == 0U || m.s_pred_count == m.s_count) &&
         region_id_ok(m.region) && m.region_count <= kRegionLimit;
}

bool valid(const cbla_ConfigGet&) { return true; }

bool valid(const cbla_ConfigSet& m) { return m.values_count <= capacity_of(m.values); }

bool valid(const cbla_TelemetryRate&) { return true; }

bool valid(const cbla_ConfigReply& m) {
  if (m.reason > static_cast<uint8_t>(_cbla_ReasonCode_MAX)) {
    return false;
  }
  if (m.accepted != (m.reason == static_cast<uint8_t>(cbla_ReasonCode_REASON_OK))) {
    return false;
  }
  if (std::memchr(m.reason_text, '\0', sizeof(m.reason_text)) == nullptr) {
    return false;  // unterminated (only possible on the encode side)
  }
  if (m.values_count > capacity_of(m.values)) {
    return false;
  }
  for (pb_size_t i = 0U; i < m.values_count; ++i) {
    if (!param_id_ok(m.values[i].id)) {
      return false;  // the board reports only parameters it has
    }
  }
  return true;
}

bool valid(const cbla_TreeRequest&) { return true; }

bool valid(const cbla_TreeRegion& m) {
  if (m.node >= kMaxNodesPerBoard || m.region_count == 0U || m.region_count > kRegionLimit ||
      m.region_index >= m.region_count || !region_id_ok(m.region_id) || !region_link_ok(m.parent) ||
      m.parent == m.region_id || m.coefficients_count > capacity_of(m.coefficients)) {
    return false;
  }
  const bool no_children = m.left == kNoRegionId && m.right == kNoRegionId;
  if (m.is_leaf) {
    return no_children;
  }
  // An inner region has two distinct children, a cut dimension, no model.
  return region_id_ok(m.left) && region_id_ok(m.right) && m.left != m.right && m.left != m.region_id &&
         m.right != m.region_id && m.split_dim < kInputLimit && m.coefficients_count == 0U;
}

bool valid(const cbla_InstallationGet&) { return true; }

bool valid(const cbla_InstallationSet& m) {
  return m.neighbours_count <= capacity_of(m.neighbours) && std::memchr(m.name, '\0', sizeof(m.name)) != nullptr;
}

bool valid(const cbla_InstallationReply& m) {
  if (m.reason > static_cast<uint8_t>(_cbla_ReasonCode_MAX) ||
      m.accepted != (m.reason == static_cast<uint8_t>(cbla_ReasonCode_REASON_OK))) {
    return false;
  }
  if (std::memchr(m.reason_text, '\0', sizeof(m.reason_text)) == nullptr ||
      std::memchr(m.name, '\0', sizeof(m.name)) == nullptr) {
    return false;
  }
  // What a board stores is a valid installation: ids 1..127, at most 3 Tentacles.
  if (m.neighbours_count > capacity_of(m.neighbours) || m.tentacles > kMaxTentacles || m.board_id < kMinNodeId ||
      m.board_id > kMaxNodeId) {
    return false;
  }
  for (pb_size_t i = 0U; i < m.neighbours_count; ++i) {
    if (m.neighbours[i] < kMinNodeId || m.neighbours[i] > kMaxNodeId) {
      return false;
    }
  }
  return true;
}

bool valid(const cbla_FaultReport& m) {
  return (m.node < kMaxNodesPerBoard || m.node == kWholeBoard) && m.code >= 1U &&
         m.code <= static_cast<uint8_t>(_cbla_FaultCode_MAX);
}

// ------------------------------------------------------- encode / decode

#define CBLA_BUS_CODEC(T)                                                 \
  bool encode(const cbla_##T& m, uint8_t* buf, size_t cap, size_t* len) { \
    return encode_with(cbla_##T##_fields, m, buf, cap, len);              \
  }                                                                       \
  DecodeStatus decode(const uint8_t* buf, size_t len, cbla_##T* m) {      \
    return decode_with(cbla_##T##_fields, buf, len, m);                   \
  }
CBLA_BUS_CODEC(IrShare)
CBLA_BUS_CODEC(ActivityShare)
CBLA_BUS_CODEC(Heartbeat)
CBLA_BUS_CODEC(StepTelemetry)
CBLA_BUS_CODEC(ConfigGet)
CBLA_BUS_CODEC(ConfigSet)
CBLA_BUS_CODEC(TelemetryRate)
CBLA_BUS_CODEC(ConfigReply)
CBLA_BUS_CODEC(TreeRequest)
CBLA_BUS_CODEC(TreeRegion)
CBLA_BUS_CODEC(FaultReport)
CBLA_BUS_CODEC(InstallationGet)
CBLA_BUS_CODEC(InstallationSet)
CBLA_BUS_CODEC(InstallationReply)
#undef CBLA_BUS_CODEC

namespace {
// The one place that maps a kind to the Message member carrying it: calls
// f(member) and returns its result, or `unknown` for a kind outside the enum.
template <typename M, typename F, typename R>
R with_member(Kind kind, M& m, F&& f, R unknown) {
  switch (kind) {
    case Kind::kIrShare: return f(m.ir_share);
    case Kind::kFaultReport: return f(m.fault_report);
    case Kind::kConfigSet: return f(m.config_set);
    case Kind::kConfigGet: return f(m.config_get);
    case Kind::kTelemetryRate: return f(m.telemetry_rate);
    case Kind::kConfigReply: return f(m.config_reply);
    case Kind::kHeartbeat: return f(m.heartbeat);
    case Kind::kTreeRequest: return f(m.tree_request);
    case Kind::kStepTelemetry: return f(m.step_telemetry);
    case Kind::kTreeRegion: return f(m.tree_region);
    case Kind::kInstallationGet: return f(m.installation_get);
    case Kind::kInstallationSet: return f(m.installation_set);
    case Kind::kInstallationReply: return f(m.installation_reply);
    case Kind::kActivityShare: return f(m.activity_share);
  }
  return unknown;
}
}  // namespace

DecodeStatus decode_message(Kind kind, const uint8_t* payload, size_t len, Message* out) {
  if (out == nullptr) {
    return DecodeStatus::kUndecodable;
  }
  out->kind = kind;
  return with_member(
      kind, *out, [&](auto& member) { return decode(payload, len, &member); }, DecodeStatus::kUndecodable);
}

bool encode_message(const Message& m, uint8_t* buf, size_t cap, size_t* len) {
  return with_member(
      m.kind, m, [&](const auto& member) { return encode(member, buf, cap, len); }, false);
}

bool decode_transfer(const RxTransfer& t, Message* out, Reassembler* rx) {
  const DecodeStatus st = decode_message(t.id.kind, t.payload, t.size, out);
  if (rx != nullptr) {
    if (st == DecodeStatus::kUndecodable) {
      rx->count_undecodable();
    } else if (st == DecodeStatus::kOutOfRange) {
      rx->count_out_of_range();
    }
  }
  return st == DecodeStatus::kOk;
}

}  // namespace bus
