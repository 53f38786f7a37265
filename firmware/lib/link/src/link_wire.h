// What the parts of BoardLink (board_link.cpp, config_service.cpp,
// tree_dump.cpp, telemetry.cpp) share: the wire's reason and fault codes as
// the one-byte values the messages carry.
#pragma once
#include <cstdint>

#include "bus/messages.h"

namespace boardlink {

inline constexpr uint8_t kOk = static_cast<uint8_t>(cbla_ReasonCode_REASON_OK);
inline constexpr uint8_t kUnknownNode = static_cast<uint8_t>(cbla_ReasonCode_REASON_UNKNOWN_NODE);
inline constexpr uint8_t kUnknownParam = static_cast<uint8_t>(cbla_ReasonCode_REASON_UNKNOWN_PARAM);
inline constexpr uint8_t kOutOfRange = static_cast<uint8_t>(cbla_ReasonCode_REASON_OUT_OF_RANGE);
inline constexpr uint8_t kBusy = static_cast<uint8_t>(cbla_ReasonCode_REASON_BUSY);
inline constexpr uint8_t kStorageError = static_cast<uint8_t>(cbla_ReasonCode_REASON_STORAGE_ERROR);
inline constexpr uint8_t kMalformed = static_cast<uint8_t>(cbla_ReasonCode_REASON_MALFORMED);
inline constexpr uint32_t kFaultConfigCorrupt = static_cast<uint32_t>(cbla_FaultCode_FAULT_CONFIG_CORRUPT);

}  // namespace boardlink
