#include "simbus/socketcand_protocol.h"

#include <cstdio>
#include <cstring>

namespace cbla::simbus::socketcand {

namespace {

constexpr char kHex[] = "0123456789ABCDEF";

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Parses 1..max_digits hex digits; false on anything else.
bool parse_hex(const char* s, size_t n, size_t max_digits, uint32_t* out) {
  if (n == 0U || n > max_digits) return false;
  uint32_t v = 0U;
  for (size_t i = 0; i < n; ++i) {
    const int d = hex_value(s[i]);
    if (d < 0) return false;
    v = (v << 4U) | static_cast<uint32_t>(d);
  }
  *out = v;
  return true;
}

struct Token {
  const char* p;
  size_t n;
};

bool token_is(const Token& t, const char* word) {
  const size_t wl = std::strlen(word);
  return t.n == wl && std::memcmp(t.p, word, wl) == 0;
}

}  // namespace

size_t format_frame(const bus::CanFrame& frame, uint64_t timestamp_us, char* out, size_t cap) {
  if (!bus::frame_is_valid(frame) || out == nullptr || cap < kMaxFrameText) return 0U;
  const unsigned long long secs = static_cast<unsigned long long>(timestamp_us / 1000000U);
  const unsigned long long usecs = static_cast<unsigned long long>(timestamp_us % 1000000U);
  int n = std::snprintf(out, cap, "< frame %08X %llu.%06llu ", static_cast<unsigned>(frame.id), secs, usecs);
  if (n <= 0) return 0U;
  size_t len = static_cast<size_t>(n);
  if (len + 2U * frame.len + 3U > cap) return 0U;
  for (uint8_t i = 0; i < frame.len; ++i) {
    out[len++] = kHex[frame.data[i] >> 4U];
    out[len++] = kHex[frame.data[i] & 0x0FU];
  }
  out[len++] = ' ';
  out[len++] = '>';
  if (len < cap) out[len] = '\0';
  return len;
}

bool valid_channel_name(const char* name, size_t len) {
  if (name == nullptr || len == 0U || len > kMaxChannelName) return false;
  for (size_t i = 0; i < len; ++i) {
    const char c = name[i];
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

Command parse_command(const char* body, size_t len) {
  Command cmd;
  cmd.kind = CommandKind::kMalformed;
  if (body == nullptr) return cmd;
  // Tokenise on whitespace; anything non-printable makes the message malformed.
  constexpr size_t kMaxTokens = 12U;  // send ID LEN + 8 bytes = 11
  Token tok[kMaxTokens];
  size_t ntok = 0U;
  size_t i = 0U;
  while (i < len) {
    const char c = body[i];
    if (is_space(c)) {
      ++i;
      continue;
    }
    if (static_cast<unsigned char>(c) < 0x21U || static_cast<unsigned char>(c) > 0x7EU) return cmd;
    const size_t start = i;
    while (i < len && !is_space(body[i])) {
      const unsigned char b = static_cast<unsigned char>(body[i]);
      if (b < 0x21U || b > 0x7EU) return cmd;
      ++i;
    }
    if (ntok >= kMaxTokens) return cmd;  // more words than any command has
    tok[ntok++] = Token{body + start, i - start};
  }
  if (ntok == 0U) return cmd;

  const Token& verb = tok[0];
  if (token_is(verb, "open")) {
    if (ntok != 2U || !valid_channel_name(tok[1].p, tok[1].n)) return cmd;
    std::memcpy(cmd.channel, tok[1].p, tok[1].n);
    cmd.channel[tok[1].n] = '\0';
    cmd.kind = CommandKind::kOpen;
    return cmd;
  }
  if (token_is(verb, "rawmode") || token_is(verb, "bcmmode") || token_is(verb, "echo")) {
    if (ntok != 1U) return cmd;
    cmd.kind = token_is(verb, "rawmode")   ? CommandKind::kRawMode
               : token_is(verb, "bcmmode") ? CommandKind::kBcmMode
                                           : CommandKind::kEcho;
    return cmd;
  }
  if (token_is(verb, "send")) {
    if (ntok < 3U) return cmd;
    // Extended ids only: exactly 8 hex digits, value within 29 bits.
    uint32_t id = 0U;
    if (tok[1].n != 8U || !parse_hex(tok[1].p, tok[1].n, 8U, &id) || (id & ~bus::kExtendedIdMask) != 0U) return cmd;
    uint32_t dlc = 0U;
    if (!parse_hex(tok[2].p, tok[2].n, 2U, &dlc) || dlc > bus::kMaxFrameData) return cmd;
    if (ntok != 3U + dlc) return cmd;
    cmd.frame.id = id;
    cmd.frame.len = static_cast<uint8_t>(dlc);
    for (uint32_t b = 0; b < dlc; ++b) {
      uint32_t v = 0U;
      if (!parse_hex(tok[3U + b].p, tok[3U + b].n, 2U, &v)) return cmd;
      cmd.frame.data[b] = static_cast<uint8_t>(v);
    }
    cmd.kind = CommandKind::kSend;
    return cmd;
  }
  cmd.kind = CommandKind::kUnknown;
  return cmd;
}

MessageSplitter::Event MessageSplitter::feed(char c) {
  if (complete_) {
    complete_ = false;
    len_ = 0U;
  }
  if (!in_message_) {
    if (c == '<') {
      in_message_ = true;
      len_ = 0U;
    } else if (!is_space(c)) {
      ++garbage_bytes_;
    }
    return Event::kNone;
  }
  if (c == '>') {
    in_message_ = false;
    complete_ = true;
    return Event::kMessage;
  }
  if (c == '<') {
    // A new opening before the close: the partial message was junk.
    ++garbage_messages_;
    garbage_bytes_ += len_ + 1U;
    len_ = 0U;
    return Event::kNone;
  }
  if (len_ >= max_len_) {
    in_message_ = false;
    len_ = 0U;
    return Event::kOverflow;
  }
  buf_[len_++] = c;
  return Event::kNone;
}

}  // namespace cbla::simbus::socketcand
