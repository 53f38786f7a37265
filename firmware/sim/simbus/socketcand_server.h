// socketcand raw-mode server on a TCP listener (default 127.0.0.1:29536), so
// python-can's `socketcand` interface (and so the host tool, can.logger,
// can.viewer) can attach to the simulated bus.
//
// Session, per client (see socketcand_protocol.h for the text format):
//   accept      -> "< hi >"
//   < open CH > -> "< ok >" (CH must equal config.channel unless that is
//                  empty) or "< error could not open bus >"
//   < rawmode > -> "< ok >", then a quiet period: python-can reads each
//                  handshake reply with a single recv() and compares it
//                  exactly, so nothing else may follow "< ok >" in the same
//                  read. Frames published meanwhile are held (bounded) and
//                  flushed when the period ends or the client sends its
//                  first message, whichever comes first.
//   raw mode    -> every published frame as "< frame ... >"; "< send ... >"
//                  from the client goes to the inbox.
// In raw mode the server never answers with "< error ... >" (python-can
// would parse it as an error frame and raise on the non-hex id); bad
// messages there are counted and ignored.
//
// Robustness: garbage between messages and malformed messages are counted
// and ignored; a message longer than max_message_len, or more than
// max_garbage_bytes of junk, drops that client only. Each client has a
// bounded output buffer; a client that does not read loses frames (counted),
// it never blocks the simulation. A client slot is never held for long by
// a client that does nothing useful: one that has not reached raw mode
// within handshake_timeout_ms is closed, so is one that left raw mode
// (`< bcmmode >`, which this server does not serve) and has said nothing
// for handshake_timeout_ms, and so is one whose pending output has not
// moved for stall_timeout_ms (it does not read, or its host vanished: the
// socket's TCP_USER_TIMEOUT is the same). When all max_clients slots are
// taken, a new client evicts the client idle longest (nothing sent to us,
// not one byte taken from us) if that is at least evict_idle_ms; a reading
// client on a live bus takes bytes at every heartbeat, so a listener such
// as `cbla log` (python-can sends nothing after its handshake) keeps its
// slot. Otherwise the new client gets "< error too many clients >" and is
// closed. Frames a
// client sends wait in a bounded inbox (at most inbox_per_client of them
// per client); a send beyond that is refused and counted (inbox_overflow),
// never lost silently.
//
// Threading contract:
// - start()/stop() from the owning thread (stop() is also run by the
//   destructor). One internal I/O thread serves every socket with poll().
// - publish() and pop_client_frame() are thread-safe and never block on the
//   network: call them from the simulation loop. publish() formats once and
//   appends to each raw-mode client's buffer under a short mutex;
//   pop_client_frame() pops from a bounded inbox.
// - stats() and client_count() are safe from any thread.
#pragma once
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bus/can_frame.h"

namespace cbla::simbus {

struct SocketcandServerConfig {
  std::string host = "127.0.0.1";  // numeric IPv4 address to bind; loopback by default
  uint16_t port = 29536U;          // 0 = any free port (see port() after start)
  std::string channel = "can0";    // required channel name; empty = any valid name
  size_t max_clients = 8U;
  size_t max_message_len = 256U;          // body of one '<...>' message, bytes
  uint64_t max_garbage_bytes = 65536U;    // junk a client may send before it is dropped
  size_t client_output_limit = 262144U;   // pending bytes per client before frames drop
  int socket_send_buffer = 65536;         // SO_SNDBUF per client (0 = kernel default): bounds
                                          // what hides in the kernel beyond the limit above
  size_t inbox_capacity = 4096U;          // frames from clients awaiting pop_client_frame()
  size_t inbox_per_client = 1024U;        // of those, at most this many from one client
  uint32_t handshake_timeout_ms = 3000U;  // connected but not in raw mode by then: closed
  uint32_t stall_timeout_ms = 10000U;     // output pending and not one byte taken for this long: closed
  uint32_t evict_idle_ms = 3000U;         // table full: a client idle this long gives its slot to a new one
  uint32_t rawmode_quiet_ms = 200U;       // see the quirk above
};

struct SocketcandStats {
  uint64_t clients_accepted = 0U;
  uint64_t clients_rejected = 0U;          // over max_clients
  uint64_t clients_closed = 0U;            // disconnected by the peer or on a socket error
  uint64_t clients_dropped_overlong = 0U;  // sent a message over max_message_len
  uint64_t clients_dropped_garbage = 0U;   // sent more junk than max_garbage_bytes
  uint64_t messages = 0U;                  // well-formed, handled messages
  uint64_t bad_messages = 0U;              // malformed, unknown or out of place
  uint64_t garbage_bytes = 0U;             // junk outside messages and broken partial messages
  uint64_t frames_from_clients = 0U;       // accepted into the inbox
  uint64_t inbox_overflow = 0U;            // valid sends refused: inbox (or the client's share) full
  uint64_t clients_reaped_handshake = 0U;  // closed: no raw mode within handshake_timeout_ms
  uint64_t clients_reaped_stalled = 0U;    // closed: output stuck for stall_timeout_ms (or the kernel's
                                           // TCP_USER_TIMEOUT of the same length expired)
  uint64_t clients_reaped_idle = 0U;       // closed: out of raw mode and silent for handshake_timeout_ms
  uint64_t clients_evicted = 0U;           // closed: idle evict_idle_ms while a new client wanted the slot
  uint64_t frames_published = 0U;          // publish() calls with a valid frame
  uint64_t frames_queued_to_clients = 0U;  // per-client copies queued
  uint64_t frames_dropped_slow = 0U;       // per-client copies lost: output buffer full
  uint64_t clients_now = 0U;
};

class SocketcandServer {
 public:
  explicit SocketcandServer(SocketcandServerConfig config = SocketcandServerConfig{});
  ~SocketcandServer();
  SocketcandServer(const SocketcandServer&) = delete;
  SocketcandServer& operator=(const SocketcandServer&) = delete;

  // Binds, listens and starts the I/O thread. False with a message in
  // *error (bad address, port in use...). Not restartable after stop().
  bool start(std::string* error = nullptr);
  // Closes every client and the listener and joins the thread. Idempotent.
  void stop();
  bool running() const { return running_.load(); }
  uint16_t port() const { return bound_port_; }
  const std::string& host() const { return config_.host; }

  // Queues one bus frame for every raw-mode client except `exclude_client`
  // (the client the frame came from, as socketcand does not echo a client's
  // own frames; 0 = nobody excluded). Thread-safe, non-blocking.
  void publish(const bus::CanFrame& frame, uint64_t timestamp_us, uint32_t exclude_client = 0U);

  // Next frame a client sent, oldest first. client_id (>= 1) identifies the
  // sender for publish(..., exclude_client). Thread-safe, non-blocking.
  bool pop_client_frame(bus::CanFrame* frame, uint32_t* client_id = nullptr);

  SocketcandStats stats() const;
  // Frames accepted from clients and not yet popped.
  size_t inbox_size() const;
  size_t client_count() const { return static_cast<size_t>(clients_now_.load()); }
  size_t raw_client_count() const { return static_cast<size_t>(raw_clients_.load()); }

 private:
  struct Client;
  void run();
  void accept_clients();
  bool read_client(Client& c);  // false: close it
  bool handle_message(Client& c, const char* body, size_t len);
  bool flush_client(Client& c);                              // false: close it; needs mu_
  void queue_text(Client& c, const char* text, size_t len);  // needs mu_
  void close_client_locked(size_t index);
  void reap_idle_locked();           // marks clients past their handshake, idle or stall timeout as closing
  bool evict_idlest_locked();        // table full: frees the slot of the client idle longest, if idle enough
  void count_socket_error(int err);  // closed by a socket error: which counter
  void wake();

  SocketcandServerConfig config_;
  int listen_fd_ = -1;
  int wake_pipe_[2] = {-1, -1};
  uint16_t bound_port_ = 0U;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> stop_{false};
  std::atomic<bool> wake_pending_{false};
  bool started_ = false;

  // mu_ guards the client list and each client's state and output buffers
  // (the I/O thread alone adds and removes clients and reads sockets).
  mutable std::mutex mu_;
  std::vector<std::unique_ptr<Client>> clients_;
  uint32_t next_client_id_ = 1U;
  mutable std::mutex inbox_mu_;
  struct InboxItem {
    bus::CanFrame frame;
    uint32_t client_id;
  };
  std::deque<InboxItem> inbox_;
  std::map<uint32_t, size_t> inbox_per_client_;  // client id -> its frames in inbox_

  std::atomic<uint64_t> clients_now_{0U};
  std::atomic<uint64_t> raw_clients_{0U};
  struct Counters {
    std::atomic<uint64_t> clients_accepted{0U}, clients_rejected{0U}, clients_closed{0U}, clients_dropped_overlong{0U},
        clients_dropped_garbage{0U}, messages{0U}, bad_messages{0U}, garbage_bytes{0U}, frames_from_clients{0U},
        inbox_overflow{0U}, frames_published{0U}, frames_queued_to_clients{0U}, frames_dropped_slow{0U},
        clients_reaped_handshake{0U}, clients_reaped_stalled{0U}, clients_reaped_idle{0U}, clients_evicted{0U};
  };
  Counters n_;
};

}  // namespace cbla::simbus
