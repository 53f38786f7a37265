#include "endpoint.h"

#include <arpa/inet.h>

namespace cbla::sim {

bool parse_host_port(const std::string& text, std::string* host, uint16_t* port) {
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0U) return false;
  const std::string h = text.substr(0, colon), p = text.substr(colon + 1U);
  if (p.empty() || p.size() > 5U) return false;
  unsigned long v = 0U;
  for (char c : p) {
    if (c < '0' || c > '9') return false;  // no sign, no hex, no trailing garbage
    v = v * 10U + static_cast<unsigned long>(c - '0');
  }
  in_addr addr{};
  if (v > 65535U || inet_pton(AF_INET, h.c_str(), &addr) != 1) return false;
  *host = h;
  *port = static_cast<uint16_t>(v);
  return true;
}

}  // namespace cbla::sim
