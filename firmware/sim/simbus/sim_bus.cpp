#include "simbus/sim_bus.h"

#include <algorithm>
#include <limits>

namespace cbla::simbus {

namespace {

constexpr uint64_t kNsPerSecond = 1000000000ULL;
constexpr uint32_t kMinBitrate = 1000U;
constexpr uint32_t kMaxBitrate = 1000000U;
// Error frame: 6-bit error flag, up to 6 more bits while the other nodes'
// flags superpose, 8-bit delimiter, then intermission.
constexpr uint32_t kErrorFlagBits = 6U;
constexpr uint32_t kMaxSuperposedBits = 6U;
constexpr uint32_t kErrorDelimiterBits = 8U;
// EOF is 7 bits; an error is placed no later than the ACK delimiter.
constexpr uint32_t kEofBits = 7U;

float clamp01(float p) {
  if (!(p > 0.0f)) return 0.0f;  // also catches NaN
  return p > 1.0f ? 1.0f : p;
}

uint64_t us_to_ns_saturating(uint64_t us) {
  constexpr uint64_t kMax = std::numeric_limits<uint64_t>::max() / 1000U;
  return us > kMax ? std::numeric_limits<uint64_t>::max() : us * 1000U;
}

const std::string kEmptyName;

}  // namespace

SimBus::SimBus(const SimBusConfig& config)
    : bitrate_(std::min(std::max(config.bitrate, kMinBitrate), kMaxBitrate)), config_(config), prng_(1U) {
  if (config_.tx_mailbox_depth == 0U) config_.tx_mailbox_depth = 1U;
  if (config_.rx_queue_depth == 0U) config_.rx_queue_depth = 1U;
  set_faults(SimBusFaults{});
}

uint64_t SimBus::bits_to_ns(uint64_t bits) const {
  // Rounded up per frame: a frame never takes less than its bit time.
  return (bits * kNsPerSecond + bitrate_ - 1U) / bitrate_;
}

int SimBus::attach(const std::string& name, uint32_t tx_depth, uint32_t rx_depth) {
  if (in_advance_ || name.empty() || ports_.size() >= kMaxPorts || find_port(name) != kInvalidPort) {
    return kInvalidPort;
  }
  Port p;
  p.name = name;
  p.tx_depth = tx_depth == 0U ? config_.tx_mailbox_depth : tx_depth;
  p.rx_depth = rx_depth == 0U ? config_.rx_queue_depth : rx_depth;
  p.online_since_ns = now_ns_;
  p.last_ready_ns = now_ns_;
  ports_.push_back(std::move(p));
  return static_cast<int>(ports_.size() - 1U);
}

int SimBus::find_port(const std::string& name) const {
  for (size_t i = 0; i < ports_.size(); ++i) {
    if (ports_[i].name == name) return static_cast<int>(i);
  }
  return kInvalidPort;
}

const std::string& SimBus::port_name(int port) const { return valid_port(port) ? ports_[port].name : kEmptyName; }

bool SimBus::send(int port, const bus::CanFrame& frame, uint32_t tag) { return enqueue(port, frame, now_ns_, tag); }

bool SimBus::send_at(int port, const bus::CanFrame& frame, uint64_t t_us, uint32_t tag) {
  return enqueue(port, frame, us_to_ns_saturating(t_us), tag);
}

bool SimBus::enqueue(int port, const bus::CanFrame& frame, uint64_t ready_ns, uint32_t tag) {
  if (!valid_port(port)) return false;
  Port& p = ports_[port];
  if (!bus::frame_is_valid(frame)) {
    ++p.stats.tx_rejected_invalid;
    return false;
  }
  if (!p.online) {
    ++p.stats.tx_rejected_offline;
    return false;
  }
  if (tx_pending(port) >= p.tx_depth) {
    ++p.stats.tx_overflow;
    return false;
  }
  Pending item;
  item.frame = frame;
  // Unused data bytes are zeroed so deliveries never carry stale bytes.
  for (uint8_t i = frame.len; i < bus::kMaxFrameData; ++i) item.frame.data[i] = 0U;
  item.ready_ns = std::max(std::max(ready_ns, now_ns_), p.last_ready_ns);
  item.tag = tag;
  p.last_ready_ns = item.ready_ns;
  p.tx.push_back(item);
  ++p.stats.tx_queued;
  return true;
}

size_t SimBus::tx_pending(int port) const {
  if (!valid_port(port)) return 0U;
  const bool own_in_flight = inflight_.active && inflight_.src == port && inflight_.has_item;
  return ports_[port].tx.size() + (own_in_flight ? 1U : 0U);
}

size_t SimBus::tx_room(int port) const {
  if (!valid_port(port) || !ports_[port].online) return 0U;
  const size_t pending = tx_pending(port);
  return pending >= ports_[port].tx_depth ? 0U : ports_[port].tx_depth - pending;
}

bool SimBus::receive(int port, Delivery* out) {
  if (!valid_port(port) || out == nullptr) return false;
  Port& p = ports_[port];
  if (p.rx.empty()) return false;
  *out = p.rx.front();
  p.rx.pop_front();
  return true;
}

size_t SimBus::rx_pending(int port) const { return valid_port(port) ? ports_[port].rx.size() : 0U; }

void SimBus::set_rx_callback(int port, RxCallback callback) {
  // Replacing a std::function while it runs is undefined; refuse it then.
  if (!valid_port(port) || in_advance_) return;
  ports_[port].callback = std::move(callback);
}

int SimBus::add_listener(RxCallback listener) {
  if (in_advance_ || !listener) return -1;
  listeners_.push_back(std::move(listener));
  return static_cast<int>(listeners_.size() - 1U);
}

void SimBus::set_faults(const SimBusFaults& faults) {
  faults_ = faults;
  faults_.drop_probability = clamp01(faults.drop_probability);
  faults_.bitflip_probability = clamp01(faults.bitflip_probability);
  faults_.error_frame_probability = clamp01(faults.error_frame_probability);
  prng_.reseed(faults.seed, 0x5b1b05ULL);
}

uint32_t SimBus::error_frame_overhead_bits() {
  return kErrorFlagBits + prng_.below(kMaxSuperposedBits + 1U) + kErrorDelimiterBits + kIntermissionBits;
}

bool SimBus::start_next(uint64_t limit_ns) {
  if (inflight_.active) return false;
  uint64_t earliest = std::numeric_limits<uint64_t>::max();
  for (const Port& p : ports_) {
    if (p.online && !p.tx.empty()) earliest = std::min(earliest, p.tx.front().ready_ns);
  }
  if (earliest == std::numeric_limits<uint64_t>::max()) return false;
  const uint64_t start = std::max(std::max(bus_free_ns_, earliest), now_ns_);
  if (start > limit_ns) return false;

  // Arbitration: lowest identifier among heads ready at `start`. For
  // all-extended traffic, comparing the 29-bit value equals comparing the
  // arbitration field bit by bit (base id, SRR, IDE, extension).
  int winner = kInvalidPort;
  uint32_t best_id = 0U;
  for (size_t i = 0; i < ports_.size(); ++i) {
    const Port& p = ports_[i];
    if (!p.online || p.tx.empty() || p.tx.front().ready_ns > start) continue;
    if (winner == kInvalidPort || p.tx.front().frame.id < best_id) {
      winner = static_cast<int>(i);
      best_id = p.tx.front().frame.id;
    }
  }
  if (winner == kInvalidPort) return false;  // cannot happen: `earliest` is ready at `start`

  InFlight f;
  f.active = true;
  f.has_item = true;
  f.src = winner;
  f.item = ports_[winner].tx.front();
  ports_[winner].tx.pop_front();
  f.start_ns = start;
  const FrameBitInfo info = frame_bit_info(f.item.frame);
  const uint32_t bits = info.total_bits;

  // Fault draws in a fixed order so a seed reproduces the same run.
  if (faults_.error_frame_probability > 0.0f && prng_.chance(faults_.error_frame_probability)) {
    f.is_error = true;
    const uint32_t last_error_bit = info.bits_to_end_of_frame() - kEofBits;
    const uint32_t at = 1U + prng_.below(last_error_bit);
    f.bits = at + error_frame_overhead_bits();
    f.deliver_ns = f.free_ns = start + bits_to_ns(f.bits);
  } else {
    f.bits = bits;
    f.drop = faults_.drop_probability > 0.0f && prng_.chance(faults_.drop_probability);
    if (!f.drop && f.item.frame.len > 0U && faults_.bitflip_probability > 0.0f &&
        prng_.chance(faults_.bitflip_probability)) {
      const uint32_t bit = prng_.below(8U * f.item.frame.len);
      f.item.frame.data[bit / 8U] = static_cast<uint8_t>(f.item.frame.data[bit / 8U] ^ (1U << (bit % 8U)));
      f.corrupt = true;
    }
    f.deliver_ns = start + bits_to_ns(info.bits_to_end_of_frame());
    f.free_ns = start + bits_to_ns(bits);
  }
  inflight_ = f;
  now_ns_ = std::max(now_ns_, start);
  return true;
}

void SimBus::deliver() {
  InFlight& f = inflight_;
  f.delivered = true;
  Port& src = ports_[f.src];
  if (f.drop) {
    ++src.stats.tx_dropped;
    ++bus_stats_.dropped;
    return;
  }
  if (f.corrupt) {
    ++src.stats.tx_corrupted;
    ++bus_stats_.corrupted;
  }
  Delivery d;
  d.frame = f.item.frame;
  d.src_port = f.src;
  d.timestamp_us = ns_to_us_up(f.deliver_ns);
  d.enqueue_us = f.item.ready_ns / 1000U;
  d.tag = f.item.tag;
  d.corrupted = f.corrupt;

  const uint64_t latency = f.deliver_ns - f.item.ready_ns;
  src.stats.latency.add(latency);
  for (Range& r : ranges_) {
    if (d.frame.id >= r.lo && d.frame.id <= r.hi) r.stats.add(latency);
  }
  // Index loop: callbacks may send (deque push) but cannot attach ports.
  for (size_t i = 0; i < ports_.size(); ++i) {
    if (static_cast<int>(i) == d.src_port) continue;
    Port& p = ports_[i];
    // A node that came online mid-frame has not synchronised to it yet.
    if (!p.online || p.online_since_ns > f.start_ns) continue;
    if (p.callback) {
      ++p.stats.rx_frames;
      p.callback(d);
    } else if (p.rx.size() >= p.rx_depth) {
      ++p.stats.rx_overflow;
    } else {
      ++p.stats.rx_frames;
      p.rx.push_back(d);
    }
  }
  for (const RxCallback& l : listeners_) l(d);
}

void SimBus::finish() {
  InFlight& f = inflight_;
  bus_stats_.busy_ns += f.free_ns - std::max(f.start_ns, std::min(stats_start_ns_, f.free_ns));
  if (valid_port(f.src)) {
    Port& p = ports_[f.src];
    if (f.is_error) {
      ++p.stats.tx_error_frames;
      p.stats.tx_error_bits += f.bits;
      ++bus_stats_.error_frames;
      bus_stats_.error_bits += f.bits;
      // Automatic retransmission: back to the head of its mailbox.
      if (f.has_item && p.online) p.tx.push_front(f.item);
    } else {
      ++p.stats.tx_frames;
      p.stats.tx_bits += f.bits;
      ++bus_stats_.frames;
      bus_stats_.data_bits += f.bits;
    }
  }
  bus_free_ns_ = f.free_ns;
  inflight_ = InFlight{};
}

void SimBus::advance_to(uint64_t t_us) {
  if (in_advance_) return;
  const uint64_t target = us_to_ns_saturating(t_us);
  if (target <= now_ns_) return;
  in_advance_ = true;
  for (;;) {
    if (inflight_.active) {
      if (!inflight_.is_error && !inflight_.delivered && inflight_.deliver_ns <= target) {
        now_ns_ = std::max(now_ns_, inflight_.deliver_ns);
        deliver();
        continue;
      }
      if (inflight_.free_ns <= target) {
        now_ns_ = std::max(now_ns_, inflight_.free_ns);
        finish();
        continue;
      }
      break;
    }
    if (!start_next(target)) break;
  }
  now_ns_ = target;
  in_advance_ = false;
}

uint64_t SimBus::next_event_us() const {
  if (inflight_.active) {
    const bool pending_delivery = !inflight_.is_error && !inflight_.delivered;
    return ns_to_us_up(pending_delivery ? inflight_.deliver_ns : inflight_.free_ns);
  }
  uint64_t earliest = std::numeric_limits<uint64_t>::max();
  for (const Port& p : ports_) {
    if (p.online && !p.tx.empty()) earliest = std::min(earliest, p.tx.front().ready_ns);
  }
  if (earliest == std::numeric_limits<uint64_t>::max()) return earliest;
  return ns_to_us_up(std::max(std::max(earliest, bus_free_ns_), now_ns_));
}

void SimBus::set_online(int port, bool online) {
  if (!valid_port(port)) return;
  Port& p = ports_[port];
  if (p.online == online) return;
  p.online = online;
  if (online) {
    p.online_since_ns = now_ns_;
    p.last_ready_ns = now_ns_;
    return;
  }
  p.stats.tx_flushed += p.tx.size();
  p.tx.clear();
  p.rx.clear();
  if (inflight_.active && inflight_.src == port && inflight_.has_item) {
    if (!inflight_.is_error && !inflight_.delivered) {
      // Transmitter reset mid-frame: the others flag an error and the frame
      // is gone. Bus time used so far plus the error frame.
      const uint64_t elapsed_ns = now_ns_ > inflight_.start_ns ? now_ns_ - inflight_.start_ns : 0U;
      const uint64_t sent_bits = std::max<uint64_t>(1U, (elapsed_ns * bitrate_ + kNsPerSecond - 1U) / kNsPerSecond);
      const uint32_t overhead = error_frame_overhead_bits();
      inflight_.is_error = true;
      inflight_.bits = static_cast<uint32_t>(sent_bits) + overhead;
      inflight_.free_ns = inflight_.deliver_ns = std::max(now_ns_, inflight_.start_ns) + bits_to_ns(overhead);
      ++p.stats.tx_flushed;
    } else if (inflight_.is_error) {
      ++p.stats.tx_flushed;  // would have been retransmitted
    }
    // A delivered frame in its intermission is complete; nothing to undo.
    inflight_.has_item = false;
  }
}

bool SimBus::is_online(int port) const { return valid_port(port) && ports_[port].online; }

int SimBus::add_latency_range(uint32_t id_lo, uint32_t id_hi) {
  if (id_lo > id_hi) return -1;
  Range r;
  r.lo = id_lo;
  r.hi = id_hi;
  ranges_.push_back(r);
  return static_cast<int>(ranges_.size() - 1U);
}

LatencyStats SimBus::range_latency(int range) const {
  if (range < 0 || static_cast<size_t>(range) >= ranges_.size()) return LatencyStats{};
  return ranges_[range].stats;
}

PortStats SimBus::port_stats(int port) const { return valid_port(port) ? ports_[port].stats : PortStats{}; }

BusStats SimBus::bus_stats() const {
  BusStats s = bus_stats_;
  if (inflight_.active) {
    const uint64_t from = std::max(inflight_.start_ns, stats_start_ns_);
    const uint64_t to = std::min(inflight_.free_ns, now_ns_);
    if (to > from) s.busy_ns += to - from;
  }
  s.elapsed_ns = now_ns_ - stats_start_ns_;
  return s;
}

void SimBus::reset_stats() {
  for (Port& p : ports_) p.stats = PortStats{};
  for (Range& r : ranges_) r.stats = LatencyStats{};
  bus_stats_ = BusStats{};
  stats_start_ns_ = now_ns_;
}

}  // namespace cbla::simbus
