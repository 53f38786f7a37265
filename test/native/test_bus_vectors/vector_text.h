// Line-level reading shared by the two vector formats of proto/vectors/
// (*.vec and rx/*.rxvec; proto/README.md, "Test vectors").
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace vector_text {

// Drops a `#` comment that is not inside double quotes.
inline std::string strip_comment(const std::string& line) {
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    if (line[i] == '"') {
      quoted = !quoted;
    } else if (line[i] == '#' && !quoted) {
      return line.substr(0, i);
    }
  }
  return line;
}

inline int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Hex digits in pairs ("-" = no bytes), at most `limit` bytes; false on anything else.
inline bool parse_hex(const std::string& text, size_t limit, std::vector<uint8_t>* out) {
  out->clear();
  if (text == "-") {
    return true;
  }
  if (text.empty() || text.size() % 2 != 0 || text.size() / 2 > limit) {
    return false;
  }
  for (size_t i = 0; i < text.size(); i += 2) {
    const int hi = hex_digit(text[i]);
    const int lo = hex_digit(text[i + 1]);
    if (hi < 0 || lo < 0) {
      return false;
    }
    out->push_back(static_cast<uint8_t>(hi * 16 + lo));
  }
  return true;
}

// Up to 8 hex digits (a frame identifier, no prefix).
inline bool parse_hex_u32(const std::string& text, uint32_t* out) {
  if (text.empty() || text.size() > 8) {
    return false;
  }
  uint32_t v = 0;
  for (char c : text) {
    const int d = hex_digit(c);
    if (d < 0) {
      return false;
    }
    v = v * 16U + static_cast<uint32_t>(d);
  }
  *out = v;
  return true;
}

// Decimal (up to 10 digits) or 0x-hex (up to 8 digits), nothing else (no
// sign, no spaces), within lo..hi.
inline bool parse_number(const std::string& text, uint64_t lo, uint64_t hi, uint64_t* out) {
  uint64_t v = 0;
  if (text.size() > 2 && text[0] == '0' && text[1] == 'x') {
    uint32_t h = 0;
    if (!parse_hex_u32(text.substr(2), &h)) {
      return false;
    }
    v = h;
  } else {
    if (text.empty() || text.size() > 10) {
      return false;
    }
    for (char c : text) {
      if (c < '0' || c > '9') {
        return false;
      }
      v = v * 10U + static_cast<uint64_t>(c - '0');
    }
  }
  if (v < lo || v > hi) {
    return false;
  }
  *out = v;
  return true;
}

}  // namespace vector_text
