// Board-side bus service: the portable glue between one board::Board and the
// sculpture bus (proto/README.md), shared by the simulator and the Teensy.
//
//   driver RX  --on_frame()-->  BoardLink  --on_remote_ir / set_params-->  Board
//   Board --BoardSink (on_step, on_ir_sample)--> BoardLink --pop_frame()--> driver TX
//
// It answers ConfigGet / ConfigSet / TelemetryRate / TreeRequest addressed to
// this board (or to every board, destination 0), publishes IrShare,
// decimated StepTelemetry, a 1 Hz Heartbeat and FaultReports, and keeps the
// accepted configuration in a ConfigStore (versioned, CRC-protected blob).
//
// All memory is inside the object (TX queue frames, reassembly slots); the
// caller owns the BoardLink (static on the Teensy). Single-threaded: call
// every method from one context (the main loop), never from an ISR.
#pragma once
#include <cstddef>
#include <cstdint>

#include "board/board.h"
#include "bus/can_frame.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "cbla/params.h"

namespace boardlink {

constexpr uint8_t kNodes = board::kNodesPerBoard;
static_assert(kNodes <= bus::kMaxNodesPerBoard, "the wire carries at most 4 nodes per board");

// ------------------------------------------------------------ persistence

// Raw byte storage of the configuration blob (EEPROM, a file, RAM). The
// blob format, its version and CRC are BoardLink's business, not the store's.
class ConfigStore {
 public:
  // Copies the stored blob into buf[0..cap); *len = its size. False when
  // nothing is stored or the medium fails (both count as "missing"). True
  // with *len = 0: something is stored but it is unreadable (corrupt). A
  // stored blob longer than cap: copy nothing, return true with *len = its
  // real size (it then reads as corrupt too).
  virtual bool load(uint8_t* buf, size_t cap, size_t* len) = 0;
  // Replaces the stored blob; false when the write (or its read-back) failed.
  virtual bool save(const uint8_t* buf, size_t len) = 0;
  // Writes made to the medium so far (wear), for the heartbeat; 0 where the
  // store cannot tell.
  virtual uint32_t writes() const { return 0U; }
  // After load(): true when a copy newer than the one loaded is on the
  // medium but damaged (intact commit mark, bad CRC or length), i.e. the
  // configuration loaded is an older one. BoardLink raises it as
  // FAULT_CONFIG_CORRUPT (detail 2) instead of rolling back silently.
  virtual bool newer_copy_damaged() const { return false; }

 protected:
  ~ConfigStore() = default;
};

// ------------------------------------------------------------ installation

// A board's installation settings (commissioning, docs/installation.md):
// its id, the nodes fitted, its neighbours, its seed and a name. Set over
// the bus (InstallationSet), kept in the blob, used from the next start
// (load_installation() before Board::init); the name applies at once.
static_assert(bus::kMaxNeighbours == board::kMaxNeighbours, "the wire carries every neighbour");
static_assert(bus::kMaxTentacles == board::kTentacles, "the wire carries every Tentacle");
constexpr size_t kNameCapacity = sizeof(cbla_InstallationSet{}.name);  // 16 bytes + NUL
static_assert(kNameCapacity == sizeof(cbla_InstallationReply{}.name), "one name size");

struct Installation {
  uint8_t board_id = 1U;
  bool protocell = true;
  uint8_t tentacles = board::kTentacles;
  uint8_t neighbour_count = 0U;
  uint8_t neighbours[board::kMaxNeighbours] = {};
  uint32_t seed = 1U;
  char name[kNameCapacity] = {};  // NUL-terminated printable ASCII
};

// nullptr when `in` is a valid installation, else why not (static text).
const char* check_installation(const Installation& in);
// Equal in what a restart would change (everything but the name).
bool same_identity(const Installation& a, const Installation& b);
// The identity a board runs with (the name is left empty).
Installation installation_of(const board::BoardConfig& cfg);
// Puts the installation's identity onto a board configuration.
void apply_installation(const Installation& in, board::BoardConfig* cfg);

// What the blob holds: per node the engine parameters and the telemetry
// decimation, plus which nodes had a value; the installation settings once
// a host has set them.
struct StoredLinkConfig {
  bool present[kNodes] = {};
  cbla::EngineParams params[kNodes] = {};
  uint16_t decimation[kNodes] = {};
  bool has_installation = false;
  Installation installation{};
};

// Layout: magic (2) | layout version (1) | node count (1) | params size (2) |
// per node: present (1), decimation (2, LE), params (sizeof EngineParams) |
// installation (version 2): present (1), board id (1), protocell (1),
// tentacles (1), neighbour count (1), neighbours (8), seed (4, LE), name (16,
// NUL-padded) | CRC-16/CCITT-FALSE over everything before it (2, MSB first).
// A different EngineParams layout changes the size field, so an old blob
// reads as corrupt rather than as garbage parameters; a version 1 blob (no
// installation) still reads.
constexpr uint16_t kBlobMagic = 0xCB1CU;
constexpr uint8_t kBlobVersion = 2U;
constexpr size_t kBlobHeader = 6U;
constexpr size_t kBlobNode = 3U + sizeof(cbla::EngineParams);
constexpr size_t kBlobInstallation = 5U + board::kMaxNeighbours + 4U + (kNameCapacity - 1U);
constexpr size_t kBlobSizeV1 = kBlobHeader + kNodes * kBlobNode + bus::kCrcSize;
constexpr size_t kBlobSize = kBlobSizeV1 + kBlobInstallation;
static_assert(kBlobSize <= 512U, "the blob must fit a small EEPROM area");

enum class BlobError : uint8_t { kOk = 0, kMissing, kCorrupt };

// The installation kept in `store`, for the caller to apply before
// Board::init: true when a host has set one (and the blob checks out).
[[nodiscard]] bool load_installation(ConfigStore* store, Installation* out);

// Serialises `c`; false when cap < kBlobSize.
[[nodiscard]] bool encode_blob(const StoredLinkConfig& c, uint8_t* buf, size_t cap, size_t* len);
// Parses and checks a blob (size, magic, version, layout, CRC, every present
// node's params validate). *out is only written on kOk.
[[nodiscard]] BlobError decode_blob(const uint8_t* buf, size_t len, StoredLinkConfig* out);

// ------------------------------------------------------------ the service

struct LinkConfig {
  uint8_t node_id = 1U;  // CAN node id = board id, 1..127
  // Telemetry decimation per node until a stored or TelemetryRate value
  // replaces it: the Protocell's 20 Hz would otherwise dominate the bus.
  uint16_t decimation[kNodes] = {10U, 1U, 1U, 1U};
  uint32_t transfer_timeout_ms = bus::kDefaultTransferTimeoutMs;
  uint64_t heartbeat_period_us = 1000000U;
  // ActivityShare period of a board whose virtual inputs are on (the
  // neighbours' board::BoardConfig::activity_timeout_s allows 3 lost).
  uint64_t activity_period_us = 1000000U;
  // Nothing stored at attach(): write the running config so the next boot
  // finds a valid blob (the Teensy's first boot). The simulator turns this
  // off so a run folder only holds a config someone set over the bus.
  bool write_defaults_on_missing = true;
};

struct LinkCounters {
  uint32_t rx_frames = 0U;        // frames given to on_frame()
  uint32_t rx_filtered = 0U;      // kinds a board does not consume (other boards' telemetry...)
  uint32_t rx_rejected = 0U;      // frames the driver could not even hand over (note_rx_rejected)
  uint32_t own_echoes = 0U;       // frames carrying our own source id (self-reception, id clash)
  uint32_t remote_ir = 0U;        // IrShares passed to the board
  uint32_t remote_activity = 0U;  // ActivityShares passed to the board
  uint32_t activity_sent = 0U;
  uint32_t activity_lost = 0U;  // refused by a full TX queue
  uint32_t requests = 0U;       // requests answered
  uint32_t config_accepted = 0U;
  uint32_t config_rejected = 0U;
  uint32_t replies_lost = 0U;  // replies / dumps refused by the TX queue
  uint32_t telemetry_sent = 0U;
  uint32_t telemetry_lost = 0U;  // refused by a full TX queue
  uint32_t ir_lost = 0U;
  uint32_t heartbeats = 0U;
  uint32_t tree_regions = 0U;        // TreeRegion transfers queued
  uint32_t tree_restarts = 0U;       // dumps restarted (new dump id) because the tree split meanwhile
  uint32_t store_faults = 0U;        // corrupt / refused blob at load, failed saves (not a blank store)
  uint32_t config_unchanged = 0U;    // accepted requests that changed nothing (so nothing was written)
  uint32_t id_changes_refused = 0U;  // InstallationSets refused for the board id (unconfirmed, in use, broadcast)
};

// Losses only the CAN driver sees (firmware/src/main.cpp), for the
// heartbeat; 0 where a driver has none (the simulator).
struct DriverCounters {
  uint32_t can_tx_aborted = 0U;      // frames withdrawn unsent (no ACK for too long)
  uint32_t can_bus_off_events = 0U;  // bus-off entries, the ones shorter than a loop pass included
  uint32_t can_rx_lost = 0U;         // frames lost in the RX ring or the hardware FIFO
};

// A neighbour's IrShares: their seq (0..255, +1 per share) shows the ones
// lost on the way. One entry per sending board seen (the first kIrSources).
struct IrSource {
  uint8_t source = 0U;  // 0 = free
  uint8_t last_seq = 0U;
  uint64_t last_us = 0U;
  uint32_t missed = 0U;
};

enum class LoadResult : uint8_t {
  kOk = 0,   // stored config applied
  kMissing,  // nothing stored: defaults (and the defaults are written)
  kCorrupt,  // bad blob: defaults, FAULT_CONFIG_CORRUPT raised
  kRefused,  // blob fine but the board refused a node's params: defaults for it, fault raised
  kOlder,    // an older stored config applied: the newest copy is damaged; fault raised (detail 2)
  kNoStore,
};

// Not itself polymorphic (so code built with RTTI can hold one while the
// library is built without): the board talks to it through sink().
class BoardLink final {
 public:
  static constexpr uint16_t kTxCapacity = 160U;  // frames (16 B each)
  static constexpr uint16_t kTreeReserve = 96U;  // frames a paced dump leaves free for everything else
  static constexpr uint8_t kRxSlots = 4U;        // only requests are multi-frame for a board
  static constexpr size_t kReasonText = sizeof(cbla_ConfigReply{}.reason_text);
  static_assert(cbla::kMaxReasonLength < kReasonText &&
                    cbla::kMaxReasonLength < sizeof(cbla_InstallationReply{}.reason_text),
                "every cbla::describe() text reaches the host whole (with its NUL)");
  static_assert(kTxCapacity >= bus::kMaxTransferFrames + kTreeReserve, "one tree region beside the reserve");
  static_assert(kTreeReserve >= 4U * 13U + 28U + 4U + 1U, "a tick's telemetry, a reply, a heartbeat and an IrShare");
  static_assert(kRxSlots >= 1U, "the reassembler needs a slot");

  // `forward` (optional) also receives every BoardSink call (the
  // simulator's CSV writer). `store` may be null: nothing persists.
  [[nodiscard]] bool init(const LinkConfig& config, ConfigStore* store, board::BoardSink* forward = nullptr);
  // The sink to give Board::init(): steps and IR samples come back here.
  board::BoardSink* sink() { return &sink_; }
  // Call after board->init(hal, sink(), ...): loads the stored configuration
  // and applies it (params per node, decimation), reporting a corrupt or
  // refused blob as FAULT_CONFIG_CORRUPT. `now_us` starts the uptime and
  // the heartbeat clock.
  [[nodiscard]] LoadResult attach(board::Board* board, uint64_t now_us);

  // One received frame from the driver (any destination, any kind).
  void on_frame(const bus::CanFrame& frame, uint64_t now_us);
  // Heartbeat timing, reassembly timeouts, paced tree dumps.
  void poll(uint64_t now_us);

  // Next frame for the controller, lowest identifier first.
  const bus::CanFrame* peek() const { return tx_.peek(); }
  bool pop_frame(bus::CanFrame* out);

  // Faults the driver detects (sensor timeout, bus off, watchdog): sets the
  // Heartbeat flag and broadcasts a FaultReport. Unknown codes are refused.
  [[nodiscard]] bool raise_fault(uint8_t node, uint32_t code, uint32_t detail);
  void clear_fault(uint32_t code);
  uint32_t fault_flags() const { return fault_flags_; }
  // Driver-side figures for the heartbeat.
  void note_step_time_us(uint32_t us) {
    if (us > max_step_us_) max_step_us_ = us;
  }
  void note_rx_rejected() { ++counters_.rx_rejected; }
  void note_driver_counters(const DriverCounters& c) { driver_ = c; }
  // IrShares missed from board `source` (0 if never heard), and in total.
  uint32_t ir_shares_missed(uint8_t source) const;
  uint32_t ir_shares_missed() const;
  static constexpr uint8_t kIrSources = 16U;
  // A neighbour silent this long restarted (its seq began again) or was cut
  // off: its next share starts a new count rather than a gap.
  static constexpr uint64_t kIrRestartUs = 1000000U;
  // No board shares faster than its shortest Protocell period (0.01 s).
  static constexpr uint64_t kIrMinPeriodUs = 10000U;
  // Shares missed between one with last_seq and the next with seq,
  // elapsed_us apart; -1 when that seq cannot be trusted: more missed than
  // could have been sent meanwhile (an IrShare is one frame without CRC, so
  // a bit flip on the wire can change its seq), a seq that went back, or a
  // sender that restarted (silent for kIrRestartUs).
  static int ir_seq_gap(uint8_t last_seq, uint8_t seq, uint64_t elapsed_us) {
    if (elapsed_us >= kIrRestartUs) return -1;
    const uint8_t gap = static_cast<uint8_t>(seq - last_seq - 1U);
    if (gap >= 128U || gap > elapsed_us / kIrMinPeriodUs) return -1;
    return gap;
  }
  // The CAN controller's transmit / receive error counters (TEC, REC), for
  // the heartbeat: a rising TEC points at wiring or termination before the
  // board goes bus-off. Clamped to the counters' 0..255 range.
  void note_controller_errors(uint32_t tec, uint32_t rec) {
    can_tec_ = tec > 255U ? 255U : static_cast<uint8_t>(tec);
    can_rec_ = rec > 255U ? 255U : static_cast<uint8_t>(rec);
  }

  // What sink() forwards: telemetry (decimated) and the IrShare.
  void on_step(const board::StepEvent& ev);
  void on_ir_sample(uint16_t ir, uint64_t t_us);

  uint16_t decimation(uint8_t node) const { return node < kNodes ? decimation_[node] : 0U; }
  bool dump_in_progress() const { return dump_.active; }
  const LinkCounters& counters() const { return counters_; }
  const bus::RxCounters& rx_counters() const { return rx_.counters(); }
  const bus::TxCounters& tx_counters() const { return tx_.counters(); }
  uint16_t tx_pending() const { return tx_.size(); }
  uint8_t node_id() const { return cfg_.node_id; }
  // The installation the next start uses (the stored one, else what runs).
  const Installation& installation() const { return installation_; }
  bool installation_stored() const { return installation_stored_; }
  // The seconds an id must be unheard before a board may take it.
  static constexpr uint64_t kIdHeardWindowUs = 5000000U;
  static constexpr uint64_t kConfirmWindowUs = 30000000U;  // a confirmation token lives this long

 private:
  class Sink final : public board::BoardSink {
   public:
    constexpr explicit Sink(BoardLink* owner) : owner_(owner) {}
    // Inline (no key function): code built with RTTI, e.g. sanitizer builds
    // of the tests, then emits the type info this no-RTTI library cannot.
    void on_step(const board::StepEvent& ev) override { owner_->on_step(ev); }
    void on_ir_sample(uint16_t ir, uint64_t t_us) override { owner_->on_ir_sample(ir, t_us); }

   private:
    BoardLink* owner_;
  };
  struct Dump {
    bool active = false;
    uint8_t to = 0U;
    uint8_t node = 0U;
    uint16_t dump_id = 0U;
    uint8_t count = 0U;
    uint8_t next = 0U;
    uint8_t order[cbla::kMaxRegions] = {};  // region ids in pre-order, fixed at the request
    uint32_t splits = 0U;                   // the engine's split count when the order was planned
  };
  // Pre-order of the node's current tree into d (false: no tree).
  bool plan_dump(const cbla::Engine& e, Dump* d) const;

  void handle(const bus::RxTransfer& t, uint64_t now_us);
  void config_get(uint8_t from, uint32_t node);
  void config_set(uint8_t from, const cbla_ConfigSet& m);
  void telemetry_rate(uint8_t from, const cbla_TelemetryRate& m);
  void tree_request(uint8_t from, uint32_t node);
  void installation_set(uint8_t from, bool broadcast, const cbla_InstallationSet& m, uint64_t now_us);
  void installation_reply(uint8_t to, uint8_t reason, const char* text, uint32_t token);
  void note_heard(uint8_t id, uint64_t now_us);
  bool id_heard(uint8_t id) const;
  void reply(uint8_t to, uint32_t node, uint8_t reason, uint8_t param, const char* text);
  void pump_dump();
  void send_heartbeat(uint64_t now_us);
  void send_activity();
  void note_ir_seq(uint8_t source, uint8_t seq, uint64_t now_us);
  [[nodiscard]] bool persist();
  // Inline: the request handlers in other files (and the analyzer) see that
  // it implies board_ != nullptr.
  bool node_exists(uint32_t node) const {
    return board_ != nullptr && node < kNodes && board_->has_node(static_cast<uint8_t>(node));
  }

  Sink sink_{this};
  LinkConfig cfg_{};
  ConfigStore* store_ = nullptr;
  board::BoardSink* forward_ = nullptr;
  board::Board* board_ = nullptr;
  bool ready_ = false;

  bus::CanFrame tx_frames_[kTxCapacity];
  bus::TxQueue tx_;
  bus::Sender sender_;
  bus::RxSlot rx_slots_[kRxSlots];
  bus::Reassembler rx_;

  uint16_t decimation_[kNodes] = {};
  uint8_t ir_seq_ = 0U;
  uint8_t activity_seq_ = 0U;
  uint64_t next_activity_us_ = 0U;
  IrSource ir_sources_[kIrSources] = {};
  DriverCounters driver_{};
  uint64_t boot_us_ = 0U;
  uint64_t next_heartbeat_us_ = 0U;
  uint32_t fault_flags_ = 0U;
  uint32_t max_step_us_ = 0U;
  uint8_t can_tec_ = 0U;
  uint8_t can_rec_ = 0U;
  uint16_t next_dump_id_ = 0U;
  Dump dump_{};
  LinkCounters counters_{};

  // Installation: the stored settings (or what runs), what runs, and the
  // pending id change waiting for its confirmation.
  Installation installation_{};
  Installation running_{};
  bool installation_stored_ = false;
  uint32_t confirm_token_ = 0U;
  uint8_t confirm_id_ = 0U;
  uint64_t confirm_until_us_ = 0U;
  // Source ids heard in this window and the one before (bit n = id n).
  uint32_t heard_[2][4] = {};
  uint64_t heard_window_start_us_ = 0U;
};

}  // namespace boardlink
