#include "simbus/socketcand_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "simbus/socketcand_protocol.h"

namespace cbla::simbus {

namespace {

using Clock = std::chrono::steady_clock;

#ifdef MSG_NOSIGNAL
constexpr int kSendFlags = MSG_NOSIGNAL;  // a vanished peer must not SIGPIPE the simulator
#else
constexpr int kSendFlags = 0;  // macOS: SO_NOSIGPIPE is set on each socket instead
#endif

constexpr char kHi[] = "< hi >";
constexpr char kOk[] = "< ok >";
constexpr char kEcho[] = "< echo >";
constexpr char kErrOpen[] = "< error could not open bus >";
constexpr char kErrUnknown[] = "< error unknown command >";
constexpr char kErrTooMany[] = "< error too many clients >";
constexpr size_t kReadChunk = 4096U;
constexpr int kMaxReadsPerRound = 16;  // fairness: at most 64 KiB per client per poll round
constexpr size_t kCompactThreshold = 65536U;

bool set_nonblocking(int fd) {
  const int flags = fcntl(fd, F_GETFL, 0);
  if (flags < 0) return false;
  if (fcntl(fd, F_SETFL, flags | O_NONBLOCK) != 0) return false;
  (void)fcntl(fd, F_SETFD, FD_CLOEXEC);
  return true;
}

void no_sigpipe(int fd) {
#ifdef SO_NOSIGPIPE
  const int one = 1;
  (void)setsockopt(fd, SOL_SOCKET, SO_NOSIGPIPE, &one, sizeof one);
#else
  (void)fd;
#endif
}

void set_error(std::string* error, const std::string& what) {
  if (error != nullptr) *error = what;
}

}  // namespace

struct SocketcandServer::Client {
  enum class State : uint8_t { kGreeted, kOpened, kRawQuiet, kRaw };
  int fd = -1;
  uint32_t id = 0U;
  State state = State::kGreeted;
  socketcand::MessageSplitter splitter;
  std::string out;  // bytes to send; out_off of them already sent
  size_t out_off = 0U;
  std::string held;  // frames published during the rawmode quiet period
  Clock::time_point quiet_until{};
  uint64_t garbage_seen = 0U;
  bool closing = false;
  bool reached_raw = false;  // the handshake was completed once
  Clock::time_point connected_at{};
  Clock::time_point last_progress{};  // output last drained or moved
  Clock::time_point last_message{};   // the client last sent a whole message (or connected)
  Clock::time_point last_active{};    // it last sent a message or took a byte of output

  explicit Client(size_t max_len) : splitter(max_len) {}
  size_t pending() const { return out.size() - out_off; }
  bool streaming() const { return state == State::kRawQuiet || state == State::kRaw; }
};

SocketcandServer::SocketcandServer(SocketcandServerConfig config) : config_(std::move(config)) {
  if (config_.max_message_len == 0U) config_.max_message_len = 1U;
  if (config_.max_message_len > socketcand::MessageSplitter::kCapacity) {
    config_.max_message_len = socketcand::MessageSplitter::kCapacity;
  }
  if (config_.inbox_capacity == 0U) config_.inbox_capacity = 1U;
}

SocketcandServer::~SocketcandServer() { stop(); }

bool SocketcandServer::start(std::string* error) {
  if (started_) {
    set_error(error, "socketcand server: already started");
    return false;
  }
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(config_.port);
  if (inet_pton(AF_INET, config_.host.c_str(), &addr.sin_addr) != 1) {
    set_error(error, "socketcand server: host must be a numeric IPv4 address, got '" + config_.host + "'");
    return false;
  }
  listen_fd_ = socket(AF_INET, SOCK_STREAM, 0);
  if (listen_fd_ < 0) {
    set_error(error, std::string("socketcand server: socket: ") + std::strerror(errno));
    return false;
  }
  const int one = 1;
  (void)setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    set_error(error, "socketcand server: bind " + config_.host + ":" + std::to_string(config_.port) + ": " +
                         std::strerror(errno));
    close(listen_fd_);
    listen_fd_ = -1;
    return false;
  }
  if (listen(listen_fd_, 16) != 0 || !set_nonblocking(listen_fd_)) {
    set_error(error, std::string("socketcand server: listen: ") + std::strerror(errno));
    close(listen_fd_);
    listen_fd_ = -1;
    return false;
  }
  sockaddr_in bound{};
  socklen_t blen = sizeof bound;
  if (getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&bound), &blen) == 0) {
    bound_port_ = ntohs(bound.sin_port);
  }
  if (pipe(wake_pipe_) != 0 || !set_nonblocking(wake_pipe_[0]) || !set_nonblocking(wake_pipe_[1])) {
    set_error(error, std::string("socketcand server: pipe: ") + std::strerror(errno));
    close(listen_fd_);
    listen_fd_ = -1;
    for (int& fd : wake_pipe_) {
      if (fd >= 0) close(fd);
      fd = -1;
    }
    return false;
  }
  started_ = true;
  running_ = true;
  thread_ = std::thread([this] { run(); });
  return true;
}

void SocketcandServer::stop() {
  if (!started_) return;
  if (thread_.joinable()) {
    stop_ = true;
    wake();
    thread_.join();
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    while (!clients_.empty()) close_client_locked(clients_.size() - 1U);
  }
  if (listen_fd_ >= 0) close(listen_fd_);
  listen_fd_ = -1;
  for (int& fd : wake_pipe_) {
    if (fd >= 0) close(fd);
    fd = -1;
  }
  running_ = false;
}

void SocketcandServer::wake() {
  if (wake_pipe_[1] < 0) return;
  if (!wake_pending_.exchange(true)) {
    const char b = 1;
    // A full pipe already guarantees a wake-up; the result can be ignored.
    const ssize_t r = write(wake_pipe_[1], &b, 1);
    (void)r;
  }
}

void SocketcandServer::queue_text(Client& c, const char* text, size_t len) {
  // Replies are tiny, but a client that asks and never reads must not grow
  // the buffer without bound either.
  if (c.pending() + len > config_.client_output_limit + 1024U) return;
  c.out.append(text, len);
}

void SocketcandServer::publish(const bus::CanFrame& frame, uint64_t timestamp_us, uint32_t exclude_client) {
  char text[socketcand::kMaxFrameText];
  const size_t n = socketcand::format_frame(frame, timestamp_us, text, sizeof text);
  if (n == 0U) return;
  ++n_.frames_published;
  if (raw_clients_.load() == 0U) return;
  bool queued = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& cp : clients_) {
      Client& c = *cp;
      if (c.closing || !c.streaming() || c.id == exclude_client) continue;
      const size_t pending = c.pending() + (c.state == Client::State::kRawQuiet ? c.held.size() : 0U);
      if (pending + n > config_.client_output_limit) {
        ++n_.frames_dropped_slow;
        continue;
      }
      (c.state == Client::State::kRaw ? c.out : c.held).append(text, n);
      ++n_.frames_queued_to_clients;
      queued = queued || c.state == Client::State::kRaw;
    }
  }
  if (queued) wake();
}

bool SocketcandServer::pop_client_frame(bus::CanFrame* frame, uint32_t* client_id) {
  if (frame == nullptr) return false;
  std::lock_guard<std::mutex> lock(inbox_mu_);
  if (inbox_.empty()) return false;
  *frame = inbox_.front().frame;
  const uint32_t from = inbox_.front().client_id;
  if (client_id != nullptr) *client_id = from;
  inbox_.pop_front();
  auto it = inbox_per_client_.find(from);
  if (it != inbox_per_client_.end() && --it->second == 0U) inbox_per_client_.erase(it);
  return true;
}

size_t SocketcandServer::inbox_size() const {
  std::lock_guard<std::mutex> lock(inbox_mu_);
  return inbox_.size();
}

SocketcandStats SocketcandServer::stats() const {
  SocketcandStats s;
  s.clients_accepted = n_.clients_accepted.load();
  s.clients_rejected = n_.clients_rejected.load();
  s.clients_closed = n_.clients_closed.load();
  s.clients_dropped_overlong = n_.clients_dropped_overlong.load();
  s.clients_dropped_garbage = n_.clients_dropped_garbage.load();
  s.messages = n_.messages.load();
  s.bad_messages = n_.bad_messages.load();
  s.garbage_bytes = n_.garbage_bytes.load();
  s.frames_from_clients = n_.frames_from_clients.load();
  s.inbox_overflow = n_.inbox_overflow.load();
  s.frames_published = n_.frames_published.load();
  s.frames_queued_to_clients = n_.frames_queued_to_clients.load();
  s.frames_dropped_slow = n_.frames_dropped_slow.load();
  s.clients_reaped_handshake = n_.clients_reaped_handshake.load();
  s.clients_reaped_stalled = n_.clients_reaped_stalled.load();
  s.clients_reaped_idle = n_.clients_reaped_idle.load();
  s.clients_evicted = n_.clients_evicted.load();
  s.clients_now = clients_now_.load();
  return s;
}

void SocketcandServer::close_client_locked(size_t index) {
  if (index >= clients_.size()) return;
  Client& c = *clients_[index];
  if (c.streaming()) --raw_clients_;
  if (c.fd >= 0) close(c.fd);
  clients_.erase(clients_.begin() + static_cast<std::ptrdiff_t>(index));
  --clients_now_;
}

void SocketcandServer::accept_clients() {
  for (;;) {
    const int fd = accept(listen_fd_, nullptr, nullptr);
    if (fd < 0) {
      if (errno == EINTR) continue;
      return;  // EAGAIN, or a transient error (ECONNABORTED, EMFILE): try next round
    }
    if (!set_nonblocking(fd)) {
      close(fd);
      continue;
    }
    no_sigpipe(fd);
    const int one = 1;
    (void)setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (config_.socket_send_buffer > 0) {
      (void)setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &config_.socket_send_buffer, sizeof config_.socket_send_buffer);
    }
#ifdef TCP_USER_TIMEOUT
    // A peer that vanished without closing (half-open) stops acknowledging:
    // the kernel then ends the connection after the stall timeout.
    if (config_.stall_timeout_ms > 0U) {
      const unsigned int user_timeout = config_.stall_timeout_ms;
      (void)setsockopt(fd, IPPROTO_TCP, TCP_USER_TIMEOUT, &user_timeout, sizeof user_timeout);
    }
#endif
    std::lock_guard<std::mutex> lock(mu_);
    if (clients_.size() >= config_.max_clients && !evict_idlest_locked()) {
      const ssize_t r = send(fd, kErrTooMany, sizeof kErrTooMany - 1U, kSendFlags);
      (void)r;
      close(fd);
      ++n_.clients_rejected;
      continue;
    }
    auto c = std::make_unique<Client>(config_.max_message_len);
    c->fd = fd;
    c->connected_at = Clock::now();
    c->last_progress = c->connected_at;
    c->last_message = c->connected_at;
    c->last_active = c->connected_at;
    c->id = next_client_id_++;
    if (next_client_id_ == 0U) next_client_id_ = 1U;  // 0 means "nobody"
    queue_text(*c, kHi, sizeof kHi - 1U);
    clients_.push_back(std::move(c));
    ++clients_now_;
    ++n_.clients_accepted;
  }
}

bool SocketcandServer::handle_message(Client& c, const char* body, size_t len) {
  const socketcand::Command cmd = socketcand::parse_command(body, len);
  using K = socketcand::CommandKind;
  using S = Client::State;
  c.last_message = Clock::now();
  c.last_active = c.last_message;

  if (cmd.kind == K::kSend && c.state != S::kGreeted) {
    ++n_.messages;
    std::lock_guard<std::mutex> lock(inbox_mu_);
    size_t& mine = inbox_per_client_[c.id];
    if (inbox_.size() >= config_.inbox_capacity || mine >= config_.inbox_per_client) {
      ++n_.inbox_overflow;  // refused, and counted: one client cannot fill the inbox for all
    } else {
      inbox_.push_back(InboxItem{cmd.frame, c.id});
      ++mine;
      ++n_.frames_from_clients;
    }
    if (mine == 0U) inbox_per_client_.erase(c.id);
    // Fall through to the quiet-period check below.
  }

  std::lock_guard<std::mutex> lock(mu_);
  if (c.state == S::kRawQuiet) {
    // The client talks, so it has finished its handshake reads.
    c.out += c.held;
    c.held.clear();
    c.state = S::kRaw;
  }
  if (cmd.kind == K::kSend && c.state != S::kGreeted) return true;

  auto reply = [&](const char* text, size_t n) { queue_text(c, text, n); };
  switch (c.state) {
    case S::kGreeted:
      if (cmd.kind == K::kOpen) {
        const bool match = config_.channel.empty() || config_.channel == cmd.channel;
        if (match) {
          ++n_.messages;
          c.state = S::kOpened;
          reply(kOk, sizeof kOk - 1U);
        } else {
          ++n_.bad_messages;
          reply(kErrOpen, sizeof kErrOpen - 1U);
        }
      } else if (cmd.kind == K::kEcho) {
        ++n_.messages;
        reply(kEcho, sizeof kEcho - 1U);
      } else {
        ++n_.bad_messages;
        reply(kErrUnknown, sizeof kErrUnknown - 1U);
      }
      return true;
    case S::kOpened:
      if (cmd.kind == K::kRawMode) {
        ++n_.messages;
        reply(kOk, sizeof kOk - 1U);
        ++raw_clients_;
        c.reached_raw = true;
        if (config_.rawmode_quiet_ms == 0U) {
          c.state = S::kRaw;
        } else {
          c.state = S::kRawQuiet;
          c.quiet_until = Clock::now() + std::chrono::milliseconds(config_.rawmode_quiet_ms);
        }
      } else if (cmd.kind == K::kBcmMode) {
        ++n_.messages;
        reply(kOk, sizeof kOk - 1U);
      } else if (cmd.kind == K::kEcho) {
        ++n_.messages;
        reply(kEcho, sizeof kEcho - 1U);
      } else {
        ++n_.bad_messages;
        reply(kErrUnknown, sizeof kErrUnknown - 1U);
      }
      return true;
    case S::kRawQuiet:
    case S::kRaw:
      // No error replies in raw mode (see the header): count and ignore.
      if (cmd.kind == K::kBcmMode) {
        ++n_.messages;
        c.state = S::kOpened;
        --raw_clients_;
        reply(kOk, sizeof kOk - 1U);
      } else if (cmd.kind == K::kEcho) {
        ++n_.messages;
        reply(kEcho, sizeof kEcho - 1U);
      } else {
        ++n_.bad_messages;
      }
      return true;
  }
  return true;
}

bool SocketcandServer::read_client(Client& c) {
  char buf[kReadChunk];
  for (int round = 0; round < kMaxReadsPerRound; ++round) {
    const ssize_t r = recv(c.fd, buf, sizeof buf, 0);
    if (r == 0) {
      ++n_.clients_closed;
      return false;
    }
    if (r < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) return true;
      count_socket_error(errno);
      return false;
    }
#ifdef TCP_QUICKACK
    // Acknowledge at once: a client with Nagle on (python-can's default)
    // otherwise holds its next small send until our delayed ACK fires.
    const int one = 1;
    (void)setsockopt(c.fd, IPPROTO_TCP, TCP_QUICKACK, &one, sizeof one);
#endif
    for (ssize_t i = 0; i < r; ++i) {
      const auto ev = c.splitter.feed(buf[i]);
      if (ev == socketcand::MessageSplitter::Event::kOverflow) {
        ++n_.clients_dropped_overlong;
        return false;
      }
      if (ev == socketcand::MessageSplitter::Event::kMessage) {
        if (!handle_message(c, c.splitter.body(), c.splitter.body_len())) return false;
      }
    }
    const uint64_t junk = c.splitter.garbage_bytes();
    if (junk != c.garbage_seen) {
      n_.garbage_bytes += junk - c.garbage_seen;
      c.garbage_seen = junk;
      if (junk > config_.max_garbage_bytes) {
        ++n_.clients_dropped_garbage;
        return false;
      }
    }
    if (static_cast<size_t>(r) < sizeof buf) return true;  // drained for now
  }
  return true;
}

void SocketcandServer::count_socket_error(int err) {
  // ETIMEDOUT: the kernel gave up on a peer that took no data for the
  // TCP_USER_TIMEOUT (the stall timeout): reaped as stalled.
  if (err == ETIMEDOUT)
    ++n_.clients_reaped_stalled;
  else
    ++n_.clients_closed;
}

void SocketcandServer::reap_idle_locked() {
  const Clock::time_point now = Clock::now();
  for (auto& cp : clients_) {
    Client& c = *cp;
    if (c.closing) continue;
    if (!c.reached_raw && config_.handshake_timeout_ms > 0U &&
        now - c.connected_at > std::chrono::milliseconds(config_.handshake_timeout_ms)) {
      c.closing = true;
      ++n_.clients_reaped_handshake;
    } else if (c.reached_raw && !c.streaming() && config_.handshake_timeout_ms > 0U &&
               now - c.last_message > std::chrono::milliseconds(config_.handshake_timeout_ms)) {
      // Left raw mode (bcm mode is not served here) and silent since: it
      // gets nothing from us and asks nothing, so it only holds a slot.
      c.closing = true;
      ++n_.clients_reaped_idle;
    } else if (c.pending() > 0U && config_.stall_timeout_ms > 0U &&
               now - c.last_progress > std::chrono::milliseconds(config_.stall_timeout_ms)) {
      c.closing = true;
      ++n_.clients_reaped_stalled;
    }
  }
}

bool SocketcandServer::evict_idlest_locked() {
  const Clock::time_point now = Clock::now();
  size_t idlest = clients_.size();
  for (size_t i = 0; i < clients_.size(); ++i) {
    const Client& c = *clients_[i];
    if (c.closing) {  // already on its way out (closed at the end of this round): take its slot now
      idlest = i;
      break;
    }
    if (idlest == clients_.size() || c.last_active < clients_[idlest]->last_active) idlest = i;
  }
  if (idlest == clients_.size()) return false;
  const Client& c = *clients_[idlest];
  if (!c.closing && now - c.last_active < std::chrono::milliseconds(config_.evict_idle_ms)) return false;
  if (!c.closing) ++n_.clients_evicted;
  close_client_locked(idlest);
  return true;
}

bool SocketcandServer::flush_client(Client& c) {
  if (c.pending() == 0U) c.last_progress = Clock::now();  // nothing owed: not stalled
  while (c.pending() > 0U) {
    const ssize_t n = send(c.fd, c.out.data() + c.out_off, c.pending(), kSendFlags);
    if (n > 0) {
      c.out_off += static_cast<size_t>(n);
      c.last_progress = Clock::now();
      c.last_active = c.last_progress;
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) break;
    count_socket_error(n < 0 ? errno : 0);
    return false;
  }
  if (c.out_off == c.out.size()) {
    c.out.clear();
    c.out_off = 0U;
  } else if (c.out_off > kCompactThreshold) {
    c.out.erase(0, c.out_off);
    c.out_off = 0U;
  }
  return true;
}

void SocketcandServer::run() {
  std::vector<pollfd> fds;
  while (!stop_.load()) {
    fds.clear();
    fds.push_back(pollfd{wake_pipe_[0], POLLIN, 0});
    fds.push_back(pollfd{listen_fd_, POLLIN, 0});
    int timeout_ms = 1000;
    {
      std::lock_guard<std::mutex> lock(mu_);
      const Clock::time_point now = Clock::now();
      for (auto& cp : clients_) {
        Client& c = *cp;
        if (c.state == Client::State::kRawQuiet) {
          if (now >= c.quiet_until) {
            c.out += c.held;
            c.held.clear();
            c.state = Client::State::kRaw;
          } else {
            const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(c.quiet_until - now).count() + 1;
            if (left < timeout_ms) timeout_ms = static_cast<int>(left);
          }
        }
        const short events = static_cast<short>(POLLIN | (c.pending() > 0U ? POLLOUT : 0));
        fds.push_back(pollfd{c.fd, events, 0});
      }
      // Wake often enough to apply the handshake and stall timeouts.
      if (!clients_.empty() && timeout_ms > 250) timeout_ms = 250;
    }
    const int pr = poll(fds.data(), static_cast<nfds_t>(fds.size()), timeout_ms);
    if (stop_.load()) break;
    if (pr < 0 && errno != EINTR) continue;
    if ((fds[0].revents & POLLIN) != 0) {
      // Drain first, then re-arm: re-arming first would let a publisher's
      // wake byte be swallowed here while the flag stays set, and the next
      // publish would then not wake us (a lost wake-up until poll times out).
      // Anything published before the re-arm is flushed below anyway.
      char drain[64];
      while (read(wake_pipe_[0], drain, sizeof drain) > 0) {}
      wake_pending_ = false;
    }
    // Only this thread adds or removes clients, so index i + 2 of fds is
    // still clients_[i] here (new clients are appended after them).
    const size_t polled = fds.size() - 2U;
    for (size_t i = 0; i < polled; ++i) {
      const short re = fds[i + 2U].revents;
      if ((re & (POLLIN | POLLHUP | POLLERR | POLLNVAL)) == 0) continue;
      Client* c = nullptr;
      {
        std::lock_guard<std::mutex> lock(mu_);
        c = clients_[i].get();
      }
      if ((re & POLLNVAL) != 0 || !read_client(*c)) {
        std::lock_guard<std::mutex> lock(mu_);
        c->closing = true;
      }
    }
    if ((fds[1].revents & POLLIN) != 0) accept_clients();
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& cp : clients_) {
      if (!cp->closing && !flush_client(*cp)) cp->closing = true;
    }
    reap_idle_locked();
    for (size_t i = clients_.size(); i > 0U; --i) {
      if (clients_[i - 1U]->closing) close_client_locked(i - 1U);
    }
  }
}

}  // namespace cbla::simbus
