// In-process classic CAN bus shared by every simulated board, in virtual time.
//
// Model (one bus, all frames 29-bit extended data frames):
// - Each attached port has a bounded TX mailbox (FIFO) and an RX side
//   (bounded queue, or a callback).
// - Whenever the bus is idle and frames are pending, arbitration picks the
//   lowest identifier among the head frames of all online ports (the head
//   only: each port sends in FIFO order, like a controller with one TX
//   queue). Equal identifiers from two ports (illegal on a real bus) are
//   broken by the lower port index so runs stay deterministic.
// - The winner occupies the bus for its exact bit time (see can_bits.h:
//   stuffing on the real bitstream, CRC-15 computed for real, fixed tail and
//   3-bit intermission). It is delivered, at the end of EOF, to every other
//   online port and to the listeners; the bus is free after intermission.
// - A port that becomes ready while a frame is on the bus waits for that
//   frame only; a higher-priority frame queued later still wins the next
//   arbitration.
// - Fault injection (SimBusFaults) is drawn from one cbla::Prng in a fixed
//   order, so the same seed and the same calls give the same deliveries.
//
// Time: the public clock is microseconds (uint64_t); internally the bus keeps
// nanoseconds so bitrates whose bit time is not a whole microsecond stay
// exact. Delivery timestamps are rounded up to the microsecond (a receiver
// never sees a frame before it has finished).
//
// Threading: a SimBus is single-threaded. All calls come from the simulation
// thread. Callbacks run synchronously inside advance_to(); from a callback
// you may call send()/send_at() (enqueued at the delivery instant),
// receive(), set_online() and the stats getters, but not attach(),
// add_listener() or advance_to() (ignored there).
#pragma once
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "bus/can_frame.h"
#include "cbla/prng.h"
#include "simbus/can_bits.h"

namespace cbla::simbus {

constexpr int kInvalidPort = -1;
constexpr size_t kMaxPorts = 1024U;

struct SimBusConfig {
  uint32_t bitrate = 1000000U;      // bit/s; clamped to [1000, 1000000] (classic CAN)
  uint32_t tx_mailbox_depth = 32U;  // default per port, frame in flight included
  uint32_t rx_queue_depth = 256U;   // default per port (ignored when a callback is set)
};

// Faults for one run. All probabilities are per transmitted frame in [0, 1]
// (out-of-range values are clamped).
struct SimBusFaults {
  uint64_t seed = 1U;
  // Frame occupies the bus but reaches no receiver (and no listener).
  float drop_probability = 0.0f;
  // One uniformly chosen data bit is flipped in the copy every receiver gets
  // (frames with data only): an undetected corruption for higher layers' CRC.
  float bitflip_probability = 0.0f;
  // Frame destroyed by an error at a random bit, followed by an error frame
  // (6-bit flag, 0..6 bits of superposed flags, 8-bit delimiter,
  // intermission); the sender retransmits it through normal arbitration.
  float error_frame_probability = 0.0f;
};

// One frame as a receiver or listener sees it.
struct Delivery {
  bus::CanFrame frame;
  int src_port = kInvalidPort;
  uint64_t timestamp_us = 0U;  // end of EOF, rounded up
  uint64_t enqueue_us = 0U;    // when the sender queued it (rounded down)
  uint32_t tag = 0U;           // opaque value given to send() (e.g. socketcand client id)
  bool corrupted = false;      // a bit-flip fault changed the data
};

using RxCallback = std::function<void(const Delivery&)>;

struct LatencyStats {
  uint64_t count = 0U;
  uint64_t sum_ns = 0U;
  uint64_t max_ns = 0U;
  double mean_us() const {
    return count == 0U ? 0.0 : static_cast<double>(sum_ns) / static_cast<double>(count) / 1000.0;
  }
  double max_us() const { return static_cast<double>(max_ns) / 1000.0; }
  void add(uint64_t ns) {
    ++count;
    sum_ns += ns;
    if (ns > max_ns) max_ns = ns;
  }
};

struct PortStats {
  // TX side.
  uint64_t tx_queued = 0U;            // accepted by send()
  uint64_t tx_overflow = 0U;          // rejected: mailbox full
  uint64_t tx_rejected_offline = 0U;  // rejected: port offline
  uint64_t tx_rejected_invalid = 0U;  // rejected: bad port/len/id
  uint64_t tx_frames = 0U;            // transmissions completed (delivered, dropped or corrupted)
  uint64_t tx_bits = 0U;              // bits of completed transmissions
  uint64_t tx_error_frames = 0U;      // attempts destroyed (each one retransmitted)
  uint64_t tx_error_bits = 0U;        // bus time of those attempts, error frames included
  uint64_t tx_dropped = 0U;           // completed but lost by a drop fault
  uint64_t tx_corrupted = 0U;         // completed with a bit flipped
  uint64_t tx_flushed = 0U;           // discarded when the port went offline
  // RX side.
  uint64_t rx_frames = 0U;    // frames handed to this port (queue or callback)
  uint64_t rx_overflow = 0U;  // frames lost because the RX queue was full
  // Queueing latency of this port's frames, enqueue -> delivery.
  LatencyStats latency;
};

struct BusStats {
  uint64_t frames = 0U;        // completed transmissions
  uint64_t data_bits = 0U;     // their bits
  uint64_t error_frames = 0U;  // destroyed attempts
  uint64_t error_bits = 0U;    // bus time of destroyed attempts, error frames included
  uint64_t dropped = 0U;
  uint64_t corrupted = 0U;
  uint64_t busy_ns = 0U;     // bus occupied within the window
  uint64_t elapsed_ns = 0U;  // window length (since construction or reset_stats)
  double load_pct() const {
    return elapsed_ns == 0U ? 0.0 : 100.0 * static_cast<double>(busy_ns) / static_cast<double>(elapsed_ns);
  }
};

class SimBus {
 public:
  explicit SimBus(const SimBusConfig& config = SimBusConfig{});

  // Adds a port (a board, the host, a talker). Names must be unique and
  // non-empty. Depth 0 means the config default. Returns kInvalidPort on
  // error. The new port is online.
  int attach(const std::string& name, uint32_t tx_depth = 0U, uint32_t rx_depth = 0U);
  int port_count() const { return static_cast<int>(ports_.size()); }
  int find_port(const std::string& name) const;
  const std::string& port_name(int port) const;  // "" for a bad index

  // Queues a frame in the port's TX mailbox, at now_us(). False (and
  // counted) when the port is bad/offline, the frame invalid or the mailbox
  // full. `tag` comes back in every Delivery of this frame.
  bool send(int port, const bus::CanFrame& frame, uint32_t tag = 0U);
  // Same, ready at t_us (raised to now and to the port's previous frame so
  // the per-port FIFO order holds). Lets a caller schedule within a step.
  bool send_at(int port, const bus::CanFrame& frame, uint64_t t_us, uint32_t tag = 0U);
  size_t tx_pending(int port) const;  // queued frames, the one in flight included
  size_t tx_room(int port) const;     // frames send() would accept now (0 when offline)

  // Receive side. Without a callback frames wait in the port's RX queue.
  bool receive(int port, Delivery* out);
  size_t rx_pending(int port) const;
  // With a callback, frames are handed to it during advance_to() instead.
  // An empty function restores queueing.
  void set_rx_callback(int port, RxCallback callback);
  // Observers of every delivered frame (logger, socketcand server). Called
  // after the ports. Returns an index (>= 0) or -1 from inside a callback.
  int add_listener(RxCallback listener);

  // Runs the bus up to t_us (no-op if t_us <= now_us()).
  void advance_to(uint64_t t_us);
  uint64_t now_us() const { return now_ns_ / 1000U; }
  uint64_t now_ns() const { return now_ns_; }
  // Earliest virtual time (us, rounded up) at which something happens
  // (a delivery, the bus freeing up, a scheduled frame becoming ready);
  // UINT64_MAX when nothing is pending. Lets a loop skip idle time.
  uint64_t next_event_us() const;
  bool bus_idle() const { return !inflight_.active; }

  // Board restarting: offline clears its TX mailbox and RX queue (a frame of
  // its own on the bus is aborted, as a reset transmitter leaves an error on
  // the wire), rejects send() and receives nothing. Back online it receives
  // only frames that start after that instant.
  void set_online(int port, bool online);
  bool is_online(int port) const;

  // Replaces the fault configuration and reseeds the fault generator.
  void set_faults(const SimBusFaults& faults);
  const SimBusFaults& faults() const { return faults_; }

  // Statistics. Latency ranges are inclusive id ranges registered up front;
  // every delivered frame (dropped ones excluded) whose id falls in a range
  // is counted there. Returns the range index, or -1 if lo > hi.
  int add_latency_range(uint32_t id_lo, uint32_t id_hi);
  LatencyStats range_latency(int range) const;
  PortStats port_stats(int port) const;
  BusStats bus_stats() const;
  // Zeroes every counter; the bus-load window restarts at now.
  void reset_stats();

  uint32_t bitrate() const { return bitrate_; }
  // Nanoseconds the given number of bits takes at the configured bitrate.
  uint64_t bits_to_ns(uint64_t bits) const;

 private:
  struct Pending {
    bus::CanFrame frame;
    uint64_t ready_ns = 0U;
    uint32_t tag = 0U;
  };
  struct Port {
    std::string name;
    uint32_t tx_depth = 0U;
    uint32_t rx_depth = 0U;
    bool online = true;
    uint64_t online_since_ns = 0U;
    uint64_t last_ready_ns = 0U;
    std::deque<Pending> tx;
    std::deque<Delivery> rx;
    RxCallback callback;
    PortStats stats;
  };
  struct Range {
    uint32_t lo = 0U;
    uint32_t hi = 0U;
    LatencyStats stats;
  };
  struct InFlight {
    bool active = false;
    bool has_item = false;  // false once the sender went offline: nothing to retransmit
    bool is_error = false;  // an error-destroyed attempt (frame goes back to its port)
    bool delivered = false;
    bool drop = false;
    bool corrupt = false;
    int src = kInvalidPort;
    Pending item;
    uint32_t bits = 0U;
    uint64_t start_ns = 0U;
    uint64_t deliver_ns = 0U;
    uint64_t free_ns = 0U;
  };

  bool valid_port(int port) const { return port >= 0 && static_cast<size_t>(port) < ports_.size(); }
  bool enqueue(int port, const bus::CanFrame& frame, uint64_t ready_ns, uint32_t tag);
  // Starts the next transmission if one can begin at or before limit_ns.
  bool start_next(uint64_t limit_ns);
  void deliver();
  void finish();
  uint32_t error_frame_overhead_bits();
  static uint64_t ns_to_us_up(uint64_t ns) { return ns / 1000U + (ns % 1000U != 0U ? 1U : 0U); }

  uint32_t bitrate_;
  SimBusConfig config_;
  std::vector<Port> ports_;
  std::vector<RxCallback> listeners_;
  std::vector<Range> ranges_;
  SimBusFaults faults_;
  cbla::Prng prng_;
  InFlight inflight_;
  uint64_t now_ns_ = 0U;
  uint64_t bus_free_ns_ = 0U;  // when the bus last became idle
  bool in_advance_ = false;
  // Statistics window.
  uint64_t stats_start_ns_ = 0U;
  BusStats bus_stats_;
};

}  // namespace cbla::simbus
