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
    // (The byte after idle_enabled was padding before virtual_inputs took it:
    // decode refuses it unless 0 or 1.)
    if (c.present[n]) std::memcpy(&buf[at], &c.params[n], sizeof(cbla::EngineParams));
    at += sizeof(cbla::EngineParams);
  }
  const Installation& in = c.installation;
  buf[at++] = c.has_installation ? 1U : 0U;
  if (c.has_installation) {
    buf[at] = in.board_id;
    buf[at + 1U] = in.protocell ? 1U : 0U;
    buf[at + 2U] = in.tentacles;
    buf[at + 3U] = in.neighbour_count;
    for (uint8_t i = 0U; i < board::kMaxNeighbours; ++i)
      buf[at + 4U + i] = i < in.neighbour_count ? in.neighbours[i] : 0U;
    const size_t s = at + 4U + board::kMaxNeighbours;
    for (uint8_t k = 0U; k < 4U; ++k) buf[s + k] = static_cast<uint8_t>((in.seed >> (8U * k)) & 0xFFU);
    // The name without its terminator: NUL-padded (the buffer is zeroed).
    for (size_t i = 0U; i + 1U < kNameCapacity && in.name[i] != '\0'; ++i)
      buf[s + 4U + i] = static_cast<uint8_t>(in.name[i]);
  }
  at += kBlobInstallation - 1U;
  const uint16_t crc = blob_crc(buf, at);
  buf[at++] = static_cast<uint8_t>(crc >> 8);
  buf[at++] = static_cast<uint8_t>(crc & 0xFFU);
  *len = at;
  return at == kBlobSize;
}

BlobError decode_blob(const uint8_t* buf, size_t len, StoredLinkConfig* out) {
  if (buf == nullptr || out == nullptr || len == 0U) return BlobError::kMissing;
  if (len != kBlobSize && len != kBlobSizeV1) return BlobError::kCorrupt;
  if (blob_crc(buf, len) != 0U) return BlobError::kCorrupt;  // CRC over data + CRC is 0
  const uint16_t magic = static_cast<uint16_t>((buf[0] << 8) | buf[1]);
  const uint16_t psize = static_cast<uint16_t>(buf[4] | (buf[5] << 8));
  // Version 1 (before commissioning) has no installation section.
  const uint8_t version = len == kBlobSize ? kBlobVersion : 1U;
  if (magic != kBlobMagic || buf[2] != version || buf[3] != kNodes || psize != sizeof(cbla::EngineParams)) {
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
      uint8_t raw_idle = 0U, raw_vi = 0U;
      std::memcpy(&raw_idle, &buf[at - sizeof(p) + offsetof(cbla::EngineParams, idle_enabled)], 1U);
      std::memcpy(&raw_vi, &buf[at - sizeof(p) + offsetof(cbla::EngineParams, virtual_inputs)], 1U);
      if (raw_idle > 1U || raw_vi > 1U || cbla::validate(p) != cbla::ParamError::kOk) return BlobError::kCorrupt;
      c.params[n] = p;
    }
  }
  if (version >= 2U) {
    if (buf[at] > 1U) return BlobError::kCorrupt;
    c.has_installation = buf[at] == 1U;
    ++at;
    if (c.has_installation) {
      Installation& in = c.installation;
      if (buf[at + 1U] > 1U || buf[at + 3U] > board::kMaxNeighbours) return BlobError::kCorrupt;
      in.board_id = buf[at];
      in.protocell = buf[at + 1U] == 1U;
      in.tentacles = buf[at + 2U];
      in.neighbour_count = buf[at + 3U];
      for (uint8_t i = 0U; i < board::kMaxNeighbours; ++i) in.neighbours[i] = buf[at + 4U + i];
      const size_t s = at + 4U + board::kMaxNeighbours;
      in.seed = 0U;
      for (uint8_t k = 0U; k < 4U; ++k) in.seed |= static_cast<uint32_t>(buf[s + k]) << (8U * k);
      for (size_t i = 0U; i + 1U < kNameCapacity; ++i) in.name[i] = static_cast<char>(buf[s + 4U + i]);
      in.name[kNameCapacity - 1U] = '\0';
      if (check_installation(in) != nullptr) return BlobError::kCorrupt;
    }
  }
  *out = c;
  return BlobError::kOk;
}

}  // namespace boardlink
