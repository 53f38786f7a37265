// socketcand_testserver: runs a SimBus in real time (wall-clock paced) with
// one synthetic talker and serves it over socketcand, so python-can clients
// can be tested end to end without the full simulator.
//
// Talker pattern, frame k (k = 0, 1, 2, ...) sent at k / rate seconds:
//   id   = 0x00000100 + (k % 8)            (29-bit extended)
//   data = k as 4 bytes big-endian, then the bitwise NOT of those 4 bytes
// Frames sent by clients are put on the bus from a "host" port, so every
// other client sees them (the sender does not, as with socketcand).
//
// Usage: socketcand_testserver [--host A] [--port N] [--channel NAME]
//                              [--rate HZ] [--seconds S] [--bitrate B]
// Prints "listening on HOST:PORT" once ready (--port 0 picks a free port),
// runs until SIGINT/SIGTERM or --seconds, then prints statistics to stderr.
#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include "simbus/sim_bus.h"
#include "simbus/socketcand_bridge.h"
#include "simbus/socketcand_server.h"

namespace {

std::atomic<bool> g_stop{false};

extern "C" void on_signal(int) { g_stop = true; }

void usage(const char* argv0) {
  std::fprintf(stderr,
               "usage: %s [--host A] [--port N] [--channel NAME] [--rate HZ] [--seconds S] [--bitrate B]\n"
               "  --host     IPv4 address to listen on (default 127.0.0.1)\n"
               "  --port     TCP port, 0 = any free port (default 29536)\n"
               "  --channel  channel name clients must open (default can0)\n"
               "  --rate     talker frames per second, 1..10000 (default 100)\n"
               "  --seconds  stop after this many seconds, 0 = run until a signal (default 0)\n"
               "  --bitrate  simulated bus bitrate, 1000..1000000 (default 1000000)\n",
               argv0);
}

// Strict unsigned decimal in [lo, hi].
bool parse_uint(const char* s, unsigned long lo, unsigned long hi, unsigned long* out) {
  if (s == nullptr || *s == '\0') return false;
  for (const char* p = s; *p != '\0'; ++p) {
    if (*p < '0' || *p > '9') return false;
  }
  errno = 0;
  char* end = nullptr;
  const unsigned long v = std::strtoul(s, &end, 10);
  if (errno != 0 || end == s || *end != '\0' || v < lo || v > hi) return false;
  *out = v;
  return true;
}

bool parse_seconds(const char* s, double* out) {
  if (s == nullptr || *s == '\0') return false;
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (errno != 0 || end == s || *end != '\0' || !(v >= 0.0) || v > 1.0e7) return false;
  *out = v;
  return true;
}

bus::CanFrame talker_frame(uint32_t k) {
  bus::CanFrame f;
  f.id = 0x100U + (k % 8U);
  f.len = 8U;
  for (int i = 0; i < 4; ++i) {
    f.data[i] = static_cast<uint8_t>(k >> (24 - 8 * i));
    f.data[4 + i] = static_cast<uint8_t>(~f.data[i]);
  }
  return f;
}

}  // namespace

int main(int argc, char** argv) {
  using cbla::simbus::SimBus;
  using cbla::simbus::SimBusConfig;
  using cbla::simbus::SocketcandServer;
  using cbla::simbus::SocketcandServerConfig;

  SocketcandServerConfig scfg;
  SimBusConfig bcfg;
  unsigned long rate = 100U;
  double seconds = 0.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const char* v = i + 1 < argc ? argv[i + 1] : nullptr;
    unsigned long u = 0U;
    if (a == "--help" || a == "-h") {
      usage(argv[0]);
      return 0;
    } else if (a == "--host" && v != nullptr) {
      scfg.host = v;
    } else if (a == "--port" && parse_uint(v, 0U, 65535U, &u)) {
      scfg.port = static_cast<uint16_t>(u);
    } else if (a == "--channel" && v != nullptr) {
      scfg.channel = v;
    } else if (a == "--rate" && parse_uint(v, 1U, 10000U, &u)) {
      rate = u;
    } else if (a == "--seconds" && parse_seconds(v, &seconds)) {
    } else if (a == "--bitrate" && parse_uint(v, 1000U, 1000000U, &u)) {
      bcfg.bitrate = static_cast<uint32_t>(u);
    } else {
      std::fprintf(stderr, "socketcand_testserver: bad argument '%s'%s%s\n", a.c_str(), v ? " " : "", v ? v : "");
      usage(argv[0]);
      return 2;
    }
    ++i;
  }

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGPIPE, SIG_IGN);

  SimBus bus(bcfg);
  const int talker = bus.attach("talker");
  const int host = bus.attach("host", 1024U);
  SocketcandServer server(scfg);
  std::string error;
  if (!server.start(&error)) {
    std::fprintf(stderr, "socketcand_testserver: %s\n", error.c_str());
    return 1;
  }
  cbla::simbus::bridge_bus_to_server(bus, server, host);
  std::printf("listening on %s:%u\n", server.host().c_str(), static_cast<unsigned>(server.port()));
  std::fflush(stdout);

  using Clock = std::chrono::steady_clock;
  const Clock::time_point t0 = Clock::now();
  const uint64_t period_us = 1000000U / rate;
  const uint64_t stop_us = seconds > 0.0 ? static_cast<uint64_t>(seconds * 1.0e6) : UINT64_MAX;
  uint64_t next_talk_us = 0U;
  uint32_t k = 0U;
  uint64_t tick = 0U;
  while (!g_stop.load()) {
    const uint64_t now_us =
        static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count());
    if (now_us >= stop_us) break;
    while (next_talk_us <= now_us) {
      (void)bus.send_at(talker, talker_frame(k), next_talk_us);
      ++k;
      next_talk_us += period_us;
    }
    cbla::simbus::inject_client_frames(server, bus, host);
    bus.advance_to(now_us);
    ++tick;
    std::this_thread::sleep_until(t0 + std::chrono::milliseconds(tick));
  }
  server.stop();
  const auto ss = server.stats();
  const auto bs = bus.bus_stats();
  std::fprintf(stderr,
               "socketcand_testserver: talker_frames=%u bus_frames=%llu load_pct=%.3f clients_accepted=%llu "
               "frames_from_clients=%llu bad_messages=%llu garbage_bytes=%llu dropped_overlong=%llu "
               "dropped_slow=%llu\n",
               k, static_cast<unsigned long long>(bs.frames), bs.load_pct(),
               static_cast<unsigned long long>(ss.clients_accepted),
               static_cast<unsigned long long>(ss.frames_from_clients),
               static_cast<unsigned long long>(ss.bad_messages), static_cast<unsigned long long>(ss.garbage_bytes),
               static_cast<unsigned long long>(ss.clients_dropped_overlong),
               static_cast<unsigned long long>(ss.frames_dropped_slow));
  return 0;
}
