// The stored-configuration blob and the RAM store.
#include <cstddef>
#include <cstring>

#include "bus/crc16.h"
#include "link/board_link.h"

namespace boardlink {

namespace {

uint16_t blob_crc(const uint8_t* buf, size_t len) { return bus::crc16_add(bus::kCrcInitial, buf, len); }

}  // namespace

bool encode_blob(const StoredLinkConfig& c, uint8_t* buf, size_t cap, size_t* len) {
  if (len != nullptr) *len = 0U;
  if (buf == nullptr || len == nullptr || cap < kBlobSize) return false;
  std::memset(buf, 0, kBlobSize);
  size_t at = 0U;
  buf[at++] = static_cast<uint8_t>(kBlobMagic >> 8);
  buf[at++] = static_cast<uint8_t>(kBlobMagic & 0xFFU);
  buf[at++] = kBlobVersion;
  buf[at++] = kNodes;
  buf[at++] = static_cast<uint8_t>(sizeof(cbla::EngineParams) & 0xFFU);
  buf[at++] = static_cast<uint8_t>(sizeof(cbla::EngineParams) >> 8);
  for (uint8_t n = 0U; n < kNodes; ++n) {
    buf[at++] = c.present[n] ? 1U : 0U;
    buf[at++] = static_cast<uint8_t>(c.decimation[n] & 0xFFU);
    buf[at++] = static_cast<uint8_t>(c.decimation[n] >> 8);
    // Absent nodes stay zero. Padding bytes inside EngineParams are whatever
    // the copy holds: the CRC covers the bytes as written, so that is harmless.
    if (c.present[n]) std::memcpy(&buf[at], &c.params[n], sizeof(cbla::EngineParams));
    at += sizeof(cbla::EngineParams);
  }
  const uint16_t crc = blob_crc(buf, at);
  buf[at++] = static_cast<uint8_t>(crc >> 8);
  buf[at++] = static_cast<uint8_t>(crc & 0xFFU);
  *len = at;
  return at == kBlobSize;
}

BlobError decode_blob(const uint8_t* buf, size_t len, StoredLinkConfig* out) {
  if (buf == nullptr || out == nullptr || len == 0U) return BlobError::kMissing;
  if (len != kBlobSize) return BlobError::kCorrupt;
  if (blob_crc(buf, len) != 0U) return BlobError::kCorrupt;  // CRC over data + CRC is 0
  const uint16_t magic = static_cast<uint16_t>((buf[0] << 8) | buf[1]);
  const uint16_t psize = static_cast<uint16_t>(buf[4] | (buf[5] << 8));
  if (magic != kBlobMagic || buf[2] != kBlobVersion || buf[3] != kNodes || psize != sizeof(cbla::EngineParams)) {
    return BlobError::kCorrupt;
  }
  StoredLinkConfig c;
  size_t at = kBlobHeader;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    if (buf[at] > 1U) return BlobError::kCorrupt;
    c.present[n] = buf[at] == 1U;
    c.decimation[n] = static_cast<uint16_t>(buf[at + 1U] | (buf[at + 2U] << 8));
    at += 3U;
    cbla::EngineParams p;
    std::memcpy(&p, &buf[at], sizeof(p));
    at += sizeof(p);
    if (c.present[n]) {
      // bool fields must hold 0/1 before they are read as bool.
      uint8_t raw_idle = 0U;
      std::memcpy(&raw_idle, &buf[at - sizeof(p) + offsetof(cbla::EngineParams, idle_enabled)], 1U);
      if (raw_idle > 1U || cbla::validate(p) != cbla::ParamError::kOk) return BlobError::kCorrupt;
      c.params[n] = p;
    }
  }
  *out = c;
  return BlobError::kOk;
}

}  // namespace boardlink
