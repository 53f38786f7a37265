// The --socketcand endpoint argument.
#pragma once
#include <cstdint>
#include <string>

namespace cbla::sim {

// "IPV4:PORT" (numeric address, decimal port 0..65535, nothing else) for
// --socketcand; false for anything else.
bool parse_host_port(const std::string& text, std::string* host, uint16_t* port);

}  // namespace cbla::sim
