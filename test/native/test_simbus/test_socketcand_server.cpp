// SocketcandServer over real loopback sockets: handshake bytes, the
// python-can single-recv quirk, frames both ways, bad clients, slow clients.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "simbus/sim_bus.h"
#include "simbus/socketcand_bridge.h"
#include "simbus/socketcand_server.h"

using cbla::simbus::SocketcandServer;
using cbla::simbus::SocketcandServerConfig;

namespace {

using Clock = std::chrono::steady_clock;

class Conn {
 public:
  explicit Conn(uint16_t port, int rcvbuf = 0) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    // Before connect, so the advertised window is small from the start.
    if (rcvbuf > 0) setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ok_ = connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Conn() { close(fd_); }
  bool ok() const { return ok_; }
  void send_text(const std::string& s) {
    ASSERT_EQ(::send(fd_, s.data(), s.size(), MSG_NOSIGNAL), static_cast<ssize_t>(s.size()));
  }
  // One recv, like python-can's _expect_msg. "" on timeout, "<closed>" on EOF.
  std::string recv_once(int timeout_ms = 2000, size_t max = 256) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, timeout_ms) <= 0) return "";
    std::string buf(max, '\0');
    const ssize_t n = ::recv(fd_, buf.data(), max, 0);
    if (n <= 0) return "<closed>";
    buf.resize(static_cast<size_t>(n));
    return buf;
  }
  // Reads until `want` bytes or a timeout.
  std::string recv_some(size_t want, int timeout_ms = 2000) {
    std::string all;
    const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
    while (all.size() < want && Clock::now() < end) {
      std::string s = recv_once(50, 65536);
      if (s == "<closed>") break;
      all += s;
    }
    return all;
  }
  bool closed_by_peer(int timeout_ms = 2000) {
    const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
    while (Clock::now() < end) {
      if (recv_once(50, 65536) == "<closed>") return true;
    }
    return false;
  }
  void handshake(const std::string& channel = "can0") {
    ASSERT_EQ(recv_once(), "< hi >");
    send_text("< open " + channel + " >");
    ASSERT_EQ(recv_once(), "< ok >");
    send_text("< rawmode >");
    ASSERT_EQ(recv_once(), "< ok >");
  }
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
  bool ok_ = false;
};

SocketcandServerConfig test_config() {
  SocketcandServerConfig c;
  c.port = 0;  // any free port
  c.rawmode_quiet_ms = 50;
  return c;
}

bus::CanFrame frame(uint32_t id, uint8_t b0) {
  bus::CanFrame f;
  f.id = id;
  f.len = 1;
  f.data[0] = b0;
  return f;
}

bool wait_for(const std::function<bool()>& pred, int timeout_ms = 2000) {
  const auto end = Clock::now() + std::chrono::milliseconds(timeout_ms);
  while (Clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return pred();
}

}  // namespace

TEST(SocketcandServer, BindsLoopbackAndReportsErrors) {
  SocketcandServer s(test_config());
  std::string err;
  ASSERT_TRUE(s.start(&err)) << err;
  EXPECT_GT(s.port(), 0);
  EXPECT_FALSE(s.start(&err));
  SocketcandServerConfig bad = test_config();
  bad.host = "not-an-address";
  SocketcandServer s2(bad);
  EXPECT_FALSE(s2.start(&err));
  EXPECT_NE(err.find("IPv4"), std::string::npos);
  SocketcandServerConfig clash = test_config();
  clash.port = s.port();
  SocketcandServer s3(clash);
  EXPECT_FALSE(s3.start(&err));
  EXPECT_NE(err.find("bind"), std::string::npos);
}

TEST(SocketcandServer, HandshakeRepliesArriveAloneWhileFramesFlow) {
  SocketcandServer s(test_config());
  ASSERT_TRUE(s.start());
  std::atomic<bool> stop{false};
  // Another raw client is already streaming, and frames are published
  // continuously: the new client's handshake reads must still be exact.
  std::thread pub([&] {
    uint8_t k = 0;
    while (!stop) {
      s.publish(frame(0x100, k++), 1000);
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
  });
  for (int i = 0; i < 10; ++i) {
    Conn c(s.port());
    ASSERT_TRUE(c.ok());
    c.handshake();
    const std::string data = c.recv_some(30);
    EXPECT_EQ(data.rfind("< frame 00000100 0.001000 ", 0), 0u) << data;
  }
  stop = true;
  pub.join();
}

TEST(SocketcandServer, FramesInBothDirectionsAndNoEchoToSender) {
  SocketcandServer s(test_config());
  ASSERT_TRUE(s.start());
  Conn a(s.port());
  Conn b(s.port());
  a.handshake();
  b.handshake();
  ASSERT_TRUE(wait_for([&] { return s.raw_client_count() == 2; }));
  a.send_text("< send 00ABCDEF 2 de ad >");
  bus::CanFrame f;
  uint32_t from = 0;
  ASSERT_TRUE(wait_for([&] { return s.pop_client_frame(&f, &from); }));
  EXPECT_EQ(f.id, 0x00ABCDEFu);
  ASSERT_EQ(f.len, 2u);
  EXPECT_EQ(f.data[0], 0xDE);
  EXPECT_EQ(f.data[1], 0xAD);
  EXPECT_GE(from, 1u);
  s.publish(f, 2500001, from);  // the sim echoes it, excluding the sender
  const std::string want = "< frame 00ABCDEF 2.500001 DEAD >";
  EXPECT_EQ(b.recv_some(want.size()), want);
  EXPECT_EQ(a.recv_once(200), "");
  EXPECT_EQ(s.stats().frames_from_clients, 1u);
}

TEST(SocketcandServer, WithSimBusBridge) {
  cbla::simbus::SimBus bus;
  const int board = bus.attach("board");
  const int host = bus.attach("host");
  SocketcandServer s(test_config());
  ASSERT_TRUE(s.start());
  cbla::simbus::bridge_bus_to_server(bus, s, host);
  Conn a(s.port());
  Conn b(s.port());
  a.handshake();
  b.handshake();
  ASSERT_TRUE(wait_for([&] { return s.raw_client_count() == 2; }));
  ASSERT_TRUE(bus.send(board, frame(0x42, 7)));
  bus.advance_to(1000);
  char expect_buf[64];
  std::snprintf(expect_buf, sizeof expect_buf, "< frame 00000042 0.%06u 07 >",
                static_cast<unsigned>(cbla::simbus::frame_bits(frame(0x42, 7)) - 3u));
  const std::string expect = expect_buf;
  EXPECT_EQ(a.recv_some(expect.size()), expect);
  EXPECT_EQ(b.recv_some(expect.size()), expect);
  a.send_text("< send 00000043 1 9 >");
  ASSERT_TRUE(wait_for([&] { return cbla::simbus::inject_client_frames(s, bus, host) == 1; }));
  bus.advance_to(2000);
  cbla::simbus::Delivery d;
  ASSERT_TRUE(bus.receive(board, &d));
  EXPECT_EQ(d.frame.id, 0x43u);
  EXPECT_EQ(d.src_port, host);
  EXPECT_NE(b.recv_some(10).find("< frame 00000043 "), std::string::npos);
  EXPECT_EQ(a.recv_once(200), "");  // not echoed to its sender
}

TEST(SocketcandServer, WrongChannelIsRefused) {
  SocketcandServer s(test_config());
  ASSERT_TRUE(s.start());
  Conn c(s.port());
  ASSERT_EQ(c.recv_once(), "< hi >");
  c.send_text("< open vcan9 >");
  EXPECT_EQ(c.recv_once(), "< error could not open bus >");
  c.send_text("< rawmode >");  // not open yet
  EXPECT_EQ(c.recv_once(), "< error unknown command >");
  c.send_text("< open can0 >");
  EXPECT_EQ(c.recv_once(), "< ok >");
}

TEST(SocketcandServer, GarbageIsIgnoredAndOverlongDropsOnlyThatClient) {
  SocketcandServerConfig cfg = test_config();
  cfg.max_message_len = 64;
  SocketcandServer s(cfg);
  ASSERT_TRUE(s.start());
  Conn good(s.port());
  good.handshake();
  Conn junk(s.port());
  junk.handshake();
  // Binary junk, bad syntax, unknown commands, standard ids: all ignored.
  std::string bin;
  for (int i = 0; i < 300; ++i) bin.push_back(static_cast<char>((i * 37) & 0xFF));
  bin.erase(std::remove(bin.begin(), bin.end(), '<'), bin.end());
  junk.send_text(bin);
  junk.send_text("< send 123 1 ff >< send zz >< frame 1 2 3 >< send 00000100 1 ff >");
  bus::CanFrame f;
  uint32_t from = 0;
  ASSERT_TRUE(wait_for([&] { return s.pop_client_frame(&f, &from); }));
  EXPECT_EQ(f.id, 0x100u);  // the one good line got through
  EXPECT_GE(s.stats().bad_messages, 3u);
  EXPECT_GT(s.stats().garbage_bytes, 0u);
  // An endless message drops the client.
  junk.send_text("< send " + std::string(200, 'A'));
  EXPECT_TRUE(junk.closed_by_peer());
  EXPECT_EQ(s.stats().clients_dropped_overlong, 1u);
  // The good client is untouched.
  s.publish(frame(0x7, 1), 3);
  EXPECT_EQ(good.recv_some(30), "< frame 00000007 0.000003 01 >");
}

TEST(SocketcandServer, EndlessJunkWithoutMessagesDropsClient) {
  SocketcandServerConfig cfg = test_config();
  cfg.max_garbage_bytes = 1000;
  SocketcandServer s(cfg);
  ASSERT_TRUE(s.start());
  Conn junk(s.port());
  ASSERT_EQ(junk.recv_once(), "< hi >");
  junk.send_text(std::string(2000, 'x'));
  EXPECT_TRUE(junk.closed_by_peer());
  EXPECT_EQ(s.stats().clients_dropped_garbage, 1u);
}

TEST(SocketcandServer, SlowClientLosesFramesNeverBlocksPublisher) {
  SocketcandServerConfig cfg = test_config();
  cfg.client_output_limit = 4096;
  cfg.socket_send_buffer = 4096;
  SocketcandServer s(cfg);
  ASSERT_TRUE(s.start());
  Conn slow(s.port(), 4096);  // never reads after the handshake
  slow.handshake();
  Conn fast(s.port());
  fast.handshake();
  ASSERT_TRUE(wait_for([&] { return s.raw_client_count() == 2; }));
  std::atomic<bool> done{false};
  size_t fast_frames = 0;
  std::thread reader([&] {
    char buf[65536];
    const auto drain_until = [&](const std::function<bool()>& stop) {
      while (!stop()) {
        pollfd p{fast.fd(), POLLIN, 0};
        if (poll(&p, 1, 20) <= 0) continue;
        const ssize_t r = ::recv(fast.fd(), buf, sizeof buf, 0);
        if (r <= 0) return;
        fast_frames += static_cast<size_t>(std::count(buf, buf + r, '>'));
      }
    };
    drain_until([&] { return done.load(); });
    const auto end = Clock::now() + std::chrono::milliseconds(300);
    drain_until([&] { return Clock::now() > end; });
  });
  // 2 000 frames/s in bursts of 2 for 1.5 s: a busy bus. The reading client
  // keeps up easily; the stuck one can hold only its buffers (~4 KB here
  // plus a few KB in the kernel, i.e. some hundreds of frames).
  const int n = 3000;
  const auto t0 = Clock::now();
  double worst_publish_s = 0.0;
  for (int i = 0; i < n; ++i) {
    const auto p0 = Clock::now();
    s.publish(frame(0x200, static_cast<uint8_t>(i)), static_cast<uint64_t>(i));
    worst_publish_s = std::max(worst_publish_s, std::chrono::duration<double>(Clock::now() - p0).count());
    if (i % 2 == 1) std::this_thread::sleep_until(t0 + std::chrono::microseconds(500 * (i + 1)));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  done = true;
  reader.join();
  const auto st = s.stats();
  const uint64_t fast_dropped = static_cast<uint64_t>(n) - fast_frames;
  const uint64_t slow_dropped = st.frames_dropped_slow - fast_dropped;
  EXPECT_EQ(st.frames_queued_to_clients + st.frames_dropped_slow, 2u * n);
  EXPECT_GT(slow_dropped, static_cast<uint64_t>(n) / 2u) << "fast got " << fast_frames;
  // Generous bound for sanitizer builds on a loaded machine; a lost wake-up
  // (the I/O thread idling until its 1 s poll timeout) still fails it.
  EXPECT_GT(fast_frames, static_cast<size_t>(n) * 3u / 4u) << "dropped " << st.frames_dropped_slow;
  EXPECT_LT(worst_publish_s, 0.25);  // a mutex and a memcpy: never waits on a socket
}

TEST(SocketcandServer, TooManyClientsAndAbruptDisconnects) {
  SocketcandServerConfig cfg = test_config();
  cfg.max_clients = 2;
  SocketcandServer s(cfg);
  ASSERT_TRUE(s.start());
  {
    Conn a(s.port());
    Conn b(s.port());
    a.handshake();
    ASSERT_EQ(b.recv_once(), "< hi >");
    Conn c(s.port());
    EXPECT_EQ(c.recv_once(), "< error too many clients >");
    EXPECT_TRUE(c.closed_by_peer());
    // The server counts the refusal after closing the socket: wait for it.
    EXPECT_TRUE(wait_for([&] { return s.stats().clients_rejected == 1u; }));
    for (int i = 0; i < 1000; ++i) s.publish(frame(0x300, static_cast<uint8_t>(i)), 1);
    b.send_text("< open can");  // half a message, then gone
  }                             // a and b vanish without closing their sessions
  ASSERT_TRUE(wait_for([&] { return s.client_count() == 0; }));
  EXPECT_EQ(s.raw_client_count(), 0u);
  for (int i = 0; i < 1000; ++i) s.publish(frame(0x300, static_cast<uint8_t>(i)), 1);
  Conn d(s.port());
  d.handshake();
  s.publish(frame(0x301, 1), 2);
  EXPECT_EQ(d.recv_some(30), "< frame 00000301 0.000002 01 >");
  s.stop();  // with a client still connected
  EXPECT_FALSE(s.running());
  EXPECT_TRUE(d.closed_by_peer());
}

// Issue 12: a client's frames beyond what the host mailbox takes in one call
// stay queued (in order) instead of being dropped.
TEST(SocketcandServer, FramesBeyondTheHostMailboxWaitInTheInbox) {
  cbla::simbus::SimBus bus;
  const int board = bus.attach("board");
  const int host = bus.attach("host", 8U);  // a small mailbox
  SocketcandServer s(test_config());
  ASSERT_TRUE(s.start());
  Conn a(s.port());
  a.handshake();
  std::string burst;
  for (int k = 0; k < 56; ++k) {
    char line[48];
    std::snprintf(line, sizeof line, "< send %08x 1 %x >", 0x100 + k, k);
    burst += line;
  }
  a.send_text(burst);
  ASSERT_TRUE(wait_for([&] { return s.stats().frames_from_clients == 56U; }));
  std::vector<uint32_t> got;
  for (uint64_t t = 1000; t < 200000 && got.size() < 56U; t += 1000) {
    cbla::simbus::inject_client_frames(s, bus, host);
    bus.advance_to(t);
    cbla::simbus::Delivery d;
    while (bus.receive(board, &d)) got.push_back(d.frame.id);
  }
  ASSERT_EQ(got.size(), 56U);
  for (uint32_t k = 0; k < 56U; ++k) EXPECT_EQ(got[k], 0x100U + k);
  EXPECT_EQ(bus.port_stats(host).tx_overflow, 0U) << "never offered more than the mailbox takes";
  EXPECT_EQ(s.stats().inbox_overflow, 0U);
}

TEST(SocketcandServer, OneClientCannotFillTheInboxForAll) {
  SocketcandServerConfig c = test_config();
  c.inbox_per_client = 10U;
  SocketcandServer s(c);
  ASSERT_TRUE(s.start());
  Conn flood(s.port()), fair(s.port());
  flood.handshake();
  fair.handshake();
  std::string burst;
  for (int k = 0; k < 25; ++k) burst += "< send 00000100 1 1 >";
  flood.send_text(burst);
  ASSERT_TRUE(wait_for([&] { return s.stats().inbox_overflow == 15U; }));
  fair.send_text("< send 00000200 1 2 >");
  ASSERT_TRUE(wait_for([&] { return s.stats().frames_from_clients == 11U; }));
  EXPECT_EQ(s.stats().inbox_overflow, 15U) << "refused and counted, never lost silently";
}

TEST(SocketcandServer, SilentAndHalfOpenClientsAreReaped) {
  SocketcandServerConfig c = test_config();
  c.max_clients = 2U;
  c.handshake_timeout_ms = 300U;
  SocketcandServer s(c);
  ASSERT_TRUE(s.start());
  Conn silent(s.port());
  Conn half(s.port());
  ASSERT_EQ(silent.recv_once(), "< hi >");
  ASSERT_EQ(half.recv_once(), "< hi >");
  half.send_text("< open can0 >");
  ASSERT_EQ(half.recv_once(), "< ok >");
  {
    Conn third(s.port());
    EXPECT_NE(third.recv_once().find("too many clients"), std::string::npos);
  }
  EXPECT_TRUE(silent.closed_by_peer(2000));
  EXPECT_TRUE(half.closed_by_peer(2000));
  EXPECT_EQ(s.stats().clients_reaped_handshake, 2U);
  Conn fresh(s.port());
  fresh.handshake();  // gets in once the slots are free
  ASSERT_TRUE(wait_for([&] { return s.raw_client_count() == 1U; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  EXPECT_EQ(s.raw_client_count(), 1U) << "a client in raw mode is not reaped for being quiet";
}

TEST(SocketcandServer, AClientThatDoesNotReadIsClosedAfterTheStallTimeout) {
  SocketcandServerConfig c = test_config();
  c.stall_timeout_ms = 400U;
  c.client_output_limit = 4096U;
  c.socket_send_buffer = 4096;
  SocketcandServer s(c);
  ASSERT_TRUE(s.start());
  Conn sleepy(s.port(), 2048);
  sleepy.handshake();
  ASSERT_TRUE(wait_for([&] { return s.raw_client_count() == 1U; }));
  bus::CanFrame f = frame(0x55, 1);
  f.len = 8;
  const auto end = Clock::now() + std::chrono::seconds(5);
  while (Clock::now() < end && s.client_count() == 1U) {
    for (int k = 0; k < 50; ++k) s.publish(f, 1000U);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(s.client_count(), 0U);
  EXPECT_EQ(s.stats().clients_reaped_stalled, 1U);
  EXPECT_GT(s.stats().frames_dropped_slow, 0U);
}

// Issue 22 R2: clients that reached raw mode and then went silent (back in
// bcm mode, or in raw mode taking nothing) cannot lock the table: the first
// are reaped, the idlest gives its slot to a newcomer; a listener that
// reads keeps its slot.
TEST(SocketcandServer, ClientsSilentAfterTheHandshakeCannotLockTheTable) {
  SocketcandServerConfig c = test_config();
  c.max_clients = 3U;
  c.handshake_timeout_ms = 300U;
  c.evict_idle_ms = 400U;
  c.socket_send_buffer = 4096;  // a client that does not read stops taking bytes soon
  SocketcandServer s(c);
  ASSERT_TRUE(s.start());
  Conn listener(s.port());
  listener.handshake();
  Conn bcm(s.port());
  bcm.handshake();
  bcm.send_text("< bcmmode >");
  ASSERT_EQ(bcm.recv_once(), "< ok >");
  Conn mute(s.port(), 2048);  // raw mode, then never reads
  mute.handshake();
  std::atomic<bool> run{true};
  std::thread talk([&] {  // a busy bus (about 25 kB/s of text), the listener reads it
    for (uint8_t k = 0; run.load(); ++k) {
      bus::CanFrame f = frame(0x100, k);
      f.len = 8;
      s.publish(f, 1000U);
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
  });
  std::thread read([&] {
    while (run.load()) (void)listener.recv_once(20, 65536);
  });
  EXPECT_TRUE(bcm.closed_by_peer(2000)) << "out of raw mode and silent: reaped";
  EXPECT_EQ(s.stats().clients_reaped_idle, 1U);
  // The table has room again; fill it, then the newcomer needs the idlest slot.
  Conn filler(s.port(), 2048);
  filler.handshake();
  bool got_in = false;
  const auto end = Clock::now() + std::chrono::seconds(8);
  while (!got_in && Clock::now() < end) {
    Conn newcomer(s.port());
    got_in = newcomer.recv_once() == "< hi >";
    if (!got_in) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(got_in) << "a newcomer gets the slot of a client idle longer than evict_idle_ms";
  EXPECT_GE(s.stats().clients_evicted, 1U);
  run = false;
  talk.join();
  read.join();
  EXPECT_FALSE(listener.closed_by_peer(100)) << "the reading listener keeps its slot";
}
