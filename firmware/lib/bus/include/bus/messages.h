// nanopb glue: one encode/decode/validate/kind_of overload per message of
// proto/cbla.proto, a tagged union of all of them, and helpers that join the
// messages to the transfer layer (send() and decode_transfer()).
//
// The structs are nanopb's (cbla.pb.h, generated into the build tree): plain
// C structs, fixed arrays with `_count` fields, no callbacks. Initialise them
// with the generated `cbla_<Msg>_init_zero`.
//
// Validation ("the wire contract", proto/README.md) checks what a correct
// peer can never send: readings above 12 bits, node indices above 3, region
// links that are not region ids, unknown enum values in replies, array
// counts above their bound. Requests (ConfigGet/Set, TelemetryRate,
// TreeRequest, InstallationGet/Set) are only checked structurally: a board must answer an unknown
// node or parameter with a ConfigReply reason, not drop it.
#pragma once
#include <cstddef>
#include <cstdint>

#include "bus/can_id.h"
#include "bus/transfer.h"
#include "cbla.pb.h"

namespace bus {

// The wire contract's limits (kIrMaxValue, kMaxNodesPerBoard, kWholeBoard,
// kRegionLimit, kNoRegionId, kInputLimit) are generated from proto/cbla.proto
// into bus/wire_constants.h; messages.cpp ties them to the engine's capacities.
constexpr uint8_t kParamIdMax = _cbla_ParamId_MAX;  // ids are 1..kParamIdMax

enum class DecodeStatus : uint8_t {
  kOk = 0,
  kUndecodable,  // not valid protobuf for this message, or above a nanopb bound
  kOutOfRange,   // decodes, but breaks the wire contract (valid() is false)
};

// Wire-contract checks; also guard every loop against counts above the
// array sizes, so they are safe on any struct contents.
[[nodiscard]] bool valid(const cbla_IrShare& m);
[[nodiscard]] bool valid(const cbla_ActivityShare& m);
[[nodiscard]] bool valid(const cbla_Heartbeat& m);
[[nodiscard]] bool valid(const cbla_StepTelemetry& m);
[[nodiscard]] bool valid(const cbla_ConfigGet& m);
[[nodiscard]] bool valid(const cbla_ConfigSet& m);
[[nodiscard]] bool valid(const cbla_TelemetryRate& m);
[[nodiscard]] bool valid(const cbla_ConfigReply& m);
[[nodiscard]] bool valid(const cbla_TreeRequest& m);
[[nodiscard]] bool valid(const cbla_TreeRegion& m);
[[nodiscard]] bool valid(const cbla_FaultReport& m);
[[nodiscard]] bool valid(const cbla_InstallationGet& m);
[[nodiscard]] bool valid(const cbla_InstallationSet& m);
[[nodiscard]] bool valid(const cbla_InstallationReply& m);

// Encodes `m` into buf[0..cap); *len = bytes written. False when `m` is not
// valid() or does not fit (then *len is 0).
[[nodiscard]] bool encode(const cbla_IrShare& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_ActivityShare& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_Heartbeat& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_StepTelemetry& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_ConfigGet& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_ConfigSet& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_TelemetryRate& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_ConfigReply& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_TreeRequest& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_TreeRegion& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_FaultReport& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_InstallationGet& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_InstallationSet& m, uint8_t* buf, size_t cap, size_t* len);
[[nodiscard]] bool encode(const cbla_InstallationReply& m, uint8_t* buf, size_t cap, size_t* len);

// Decodes buf[0..len) into *m (fully overwritten) and validates it.
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_IrShare* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_ActivityShare* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_Heartbeat* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_StepTelemetry* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_ConfigGet* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_ConfigSet* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_TelemetryRate* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_ConfigReply* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_TreeRequest* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_TreeRegion* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_FaultReport* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_InstallationGet* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_InstallationSet* m);
DecodeStatus decode(const uint8_t* buf, size_t len, cbla_InstallationReply* m);

// kind_of(message): bus/wire_kinds.h, generated from the schema.

// Any message, tagged by its kind; the member named after the kind is live.
struct Message {
  Kind kind;
  union {
    cbla_IrShare ir_share;
    cbla_FaultReport fault_report;
    cbla_ConfigSet config_set;
    cbla_ConfigGet config_get;
    cbla_TelemetryRate telemetry_rate;
    cbla_ConfigReply config_reply;
    cbla_Heartbeat heartbeat;
    cbla_TreeRequest tree_request;
    cbla_StepTelemetry step_telemetry;
    cbla_TreeRegion tree_region;
    cbla_InstallationGet installation_get;
    cbla_InstallationSet installation_set;
    cbla_InstallationReply installation_reply;
    cbla_ActivityShare activity_share;
  };
};

// Decodes a payload of the given kind into the matching member of *out.
DecodeStatus decode_message(Kind kind, const uint8_t* payload, size_t len, Message* out);
// Encodes the member of `m` that m.kind names (as encode() for that type).
[[nodiscard]] bool encode_message(const Message& m, uint8_t* buf, size_t cap, size_t* len);

// Decodes a transfer that `rx` delivered; a payload that fails is counted
// by `rx` (decode_errors or range_errors; not counted when rx is null). The caller still knows
// t.id.kind and t.id.source, e.g. to answer a broken ConfigSet with
// REASON_MALFORMED.
[[nodiscard]] bool decode_transfer(const RxTransfer& t, Message* out, Reassembler* rx);

// Encodes `m` and queues it as one transfer of its kind to `destination`
// (0 for broadcast kinds). False when it is invalid (counted as the queue's
// `invalid`) or the queue is full (`overflow`).
template <typename T>
[[nodiscard]] bool send(Sender& sender, uint8_t destination, const T& m) {
  uint8_t buf[kMaxTransferPayload];
  size_t len = 0U;
  if (!encode(m, buf, sizeof(buf), &len)) {
    if (sender.queue() != nullptr) {
      sender.queue()->note_invalid();
    }
    return false;
  }
  return sender.send(kind_of(m), destination, buf, static_cast<uint16_t>(len));
}

}  // namespace bus
