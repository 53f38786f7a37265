// Text codec of the socketcand protocol, the subset python-can's
// `socketcand` interface speaks (handshake, raw mode, send):
//
//   server: < hi >                       on connect
//   client: < open CHANNEL >             server: < ok >
//   client: < rawmode >                  server: < ok >
//   server: < frame ID SECONDS.USECS HEXDATA >   for every bus frame
//   client: < send ID LEN B0 B1 ... >
//
// Messages are delimited by '<' and '>' only; python-can sends no newline.
// IDs: 8 hex digits mean an extended (29-bit) id, 3 digits a standard one
// (python-can decides extended by `len(id) != 3`). This bus is
// extended-only, so the server always writes 8 digits and rejects standard
// ids in `send`. In `send`, LEN is hex (python-can writes `%X`) and each data
// byte is 1-2 hex digits (python-can writes `%x`, unpadded). In `frame`, data
// is 2 uppercase hex digits per byte with no separator; a frame without data
// keeps both spaces ("< frame 00000100 1.000000  >"), because python-can
// indexes the data field unconditionally.
//
// Everything here is pure (no sockets) so it can be tested byte by byte.
#pragma once
#include <cstddef>
#include <cstdint>

#include "bus/can_frame.h"

namespace cbla::simbus::socketcand {

// "< frame 1FFFFFFF 18446744073709.551615 0011223344556677 >" is 57 chars.
constexpr size_t kMaxFrameText = 64U;
constexpr size_t kMaxChannelName = 15U;  // IFNAMSIZ - 1 on Linux

// Formats a bus frame as the server pushes it. Returns the length written
// (no terminator needed, but one is added if room), 0 if the frame is
// invalid or `cap` too small.
size_t format_frame(const bus::CanFrame& frame, uint64_t timestamp_us, char* out, size_t cap);

enum class CommandKind : uint8_t {
  kOpen,      // < open CHANNEL >
  kRawMode,   // < rawmode >
  kBcmMode,   // < bcmmode >
  kEcho,      // < echo >
  kSend,      // < send ID LEN B... >  (valid extended frame in `frame`)
  kUnknown,   // well-formed words, but a command this server does not serve
  kMalformed  // a known command with bad arguments, or non-printable bytes
};

struct Command {
  CommandKind kind = CommandKind::kMalformed;
  char channel[kMaxChannelName + 1U] = {};
  bus::CanFrame frame;
};

// Parses the text between '<' and '>' (exclusive), e.g. " send 00000100 1 ff ".
Command parse_command(const char* body, size_t len);

// Channel names python-can would pass ("can0", "vcan0", "sim"): 1..15 chars
// of [A-Za-z0-9_.-].
bool valid_channel_name(const char* name, size_t len);

// Splits a byte stream into '<' ... '>' message bodies. Bytes between
// messages other than whitespace are counted as garbage; a '<' inside an open
// message restarts it (the partial one counts as garbage); a body longer than
// `max_len` is an overflow (the caller drops the client).
class MessageSplitter {
 public:
  static constexpr size_t kCapacity = 1024U;
  explicit MessageSplitter(size_t max_len = 256U) : max_len_(max_len < kCapacity ? max_len : kCapacity) {}

  enum class Event : uint8_t { kNone, kMessage, kOverflow };

  // Feeds one byte. On kMessage, body()/body_len() hold the message until
  // the next call.
  Event feed(char c);
  const char* body() const { return buf_; }
  size_t body_len() const { return len_; }
  uint64_t garbage_bytes() const { return garbage_bytes_; }
  uint64_t garbage_messages() const { return garbage_messages_; }

 private:
  size_t max_len_;
  char buf_[kCapacity] = {};
  size_t len_ = 0U;
  bool in_message_ = false;
  bool complete_ = false;
  uint64_t garbage_bytes_ = 0U;
  uint64_t garbage_messages_ = 0U;
};

}  // namespace cbla::simbus::socketcand
