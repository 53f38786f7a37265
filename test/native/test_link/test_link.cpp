// BoardLink: the real board::Board on a small deterministic environment, the
// real bus encoder/decoder and transfer layer, frames exchanged through the
// real SimBus between a host port and the board port.
#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <cstring>
#include <memory>
#include <vector>

#include "../support/env_hal.h"
#include "../support/memory_config_store.h"
#include "../support/ram_medium.h"
#include "board/board.h"
#include "bus/crc16.h"
#include "bus/messages.h"
#include "bus/transfer.h"
#include "cbla/prng.h"
#include "link/board_link.h"
#include "link/slot_store.h"
#include "simbus/sim_bus.h"

namespace {

using boardlink::BoardLink;
using boardlink::LoadResult;
using cbla_test::MemoryConfigStore;

constexpr uint8_t kBoardId = 5U;
constexpr uint8_t kHostId = 127U;
constexpr uint64_t kTickUs = 10000U;

// Simple environment: the light sensor sees the LED (plus ambient and noise),
// the IR sensor a slowly drifting reading; accelerometers follow the SMA drive.
using cbla_test::EnvHal;

struct Received {
  uint8_t source = 0U;
  uint8_t destination = 0U;
  bus::Message msg;
};

// One board (Board + BoardLink) on a SimBus port, a host port with the
// host-side transfer layer, and a third port for another board's frames.
class Rig {
 public:
  explicit Rig(boardlink::ConfigStore* store, uint8_t tentacles = board::kTentacles, bool restart_only = false,
               bool virtual_inputs = false)
      : store_(store), tentacles_(tentacles), virtual_inputs_(virtual_inputs) {
    (void)restart_only;
    bus_ = std::make_unique<cbla::simbus::SimBus>();
    host_port = bus_->attach("host");
    board_port = bus_->attach("board");
    other_port = bus_->attach("other");
    EXPECT_TRUE(host_q.init(host_tx.data(), static_cast<uint16_t>(host_tx.size())));
    EXPECT_TRUE(host_sender.init(&host_q, kHostId));
    bus::RxConfig rc;
    rc.local_node_id = kHostId;
    rc.promiscuous = true;  // the host listens to everything
    EXPECT_TRUE(host_rx.init(host_slots.data(), static_cast<uint8_t>(host_slots.size()), rc));
    boot();
  }

  // (Re)starts the board: new Board and BoardLink on the same store memory.
  void boot() {
    hal = std::make_unique<EnvHal>(42U);
    hal->t_us = bus_->now_us();
    board = std::make_unique<board::Board>();
    link = std::make_unique<BoardLink>();
    boardlink::LinkConfig lc;
    lc.node_id = kBoardId;
    ASSERT_TRUE(link->init(lc, store_));
    board::BoardConfig cfg;
    cfg.board_id = kBoardId;
    cfg.tentacles = tentacles_;
    cfg.neighbours[0] = 9U;
    cfg.neighbour_count = 1U;
    cfg.protocell_params.virtual_inputs = virtual_inputs_;
    cfg.tentacle_params.virtual_inputs = virtual_inputs_;
    const char* why = nullptr;
    ASSERT_TRUE(board->init(hal.get(), link->sink(), cfg, &why)) << (why ? why : "");
    load = link->attach(board.get(), hal->t_us);
  }

  // Advances board time by `us`: ticks the board (unless frozen), moves
  // frames both ways through the bus. With link_tx false nothing new leaves
  // the board's TX queue (a congested bus); frames already on the bus still
  // arrive.
  void run(uint64_t us, bool tick_board = true, bool link_tx = true) {
    const uint64_t end = hal->t_us + us;
    while (hal->t_us < end) {
      hal->t_us += kTickUs;
      if (tick_board) board->tick();
      link->poll(hal->t_us);
      while (link_tx && link->peek() != nullptr && bus_->tx_pending(board_port) < 32U) {
        bus::CanFrame f;
        ASSERT_TRUE(link->pop_frame(&f));
        ASSERT_TRUE(bus_->send(board_port, f));
      }
      while (const bus::CanFrame* f = host_q.peek()) {
        if (bus_->tx_pending(host_port) >= 32U || !bus_->send(host_port, *f)) break;
        host_q.pop();
      }
      bus_->advance_to(hal->t_us);
      cbla::simbus::Delivery d;
      while (bus_->receive(board_port, &d)) link->on_frame(d.frame, d.timestamp_us);
      while (bus_->receive(host_port, &d)) {
        bus::RxTransfer t;
        if (!host_rx.push(d.frame, static_cast<uint32_t>(d.timestamp_us / 1000U), &t)) continue;
        Received r;
        r.source = t.id.source;
        r.destination = t.id.destination;
        if (bus::decode_transfer(t, &r.msg, &host_rx))
          rx.push_back(r);
        else
          ++host_decode_failures;
      }
      while (bus_->receive(other_port, &d)) {}
    }
  }

  template <typename T>
  void request(const T& m, uint8_t dest = kBoardId) {
    ASSERT_TRUE(bus::send(host_sender, dest, m));
  }

  // Runs (board frozen or not) until a ConfigReply from the board arrives.
  bool await_reply(cbla_ConfigReply* out, bool tick_board = true, uint64_t limit_us = 2000000U) {
    for (uint64_t waited = 0; waited < limit_us; waited += kTickUs) {
      for (size_t i = seen_; i < rx.size(); ++i) {
        if (rx[i].msg.kind == bus::Kind::kConfigReply && rx[i].source == kBoardId && rx[i].destination == kHostId) {
          *out = rx[i].msg.config_reply;
          seen_ = i + 1;
          return true;
        }
      }
      seen_ = rx.size();
      run(kTickUs, tick_board);
    }
    return false;
  }

  cbla_ConfigReply get(uint8_t node) {
    cbla_ConfigGet g = cbla_ConfigGet_init_zero;
    g.node = node;
    request(g);
    cbla_ConfigReply r = cbla_ConfigReply_init_zero;
    EXPECT_TRUE(await_reply(&r));
    return r;
  }

  cbla_ConfigReply set(uint8_t node, std::vector<std::pair<uint8_t, float>> values) {
    cbla_ConfigSet s = cbla_ConfigSet_init_zero;
    s.node = node;
    for (auto& [id, v] : values) {
      s.values[s.values_count].id = id;
      s.values[s.values_count].value = v;
      ++s.values_count;
    }
    request(s);
    cbla_ConfigReply r = cbla_ConfigReply_init_zero;
    EXPECT_TRUE(await_reply(&r));
    return r;
  }

  // TelemetryRate request; returns the board's reply.
  cbla_ConfigReply set_rate(uint32_t node, uint32_t decimation) {
    cbla_TelemetryRate tr = cbla_TelemetryRate_init_zero;
    tr.node = node;
    tr.decimation = decimation;
    request(tr);
    cbla_ConfigReply r = cbla_ConfigReply_init_zero;
    EXPECT_TRUE(await_reply(&r));
    return r;
  }

  size_t count(bus::Kind kind, size_t from = 0, int node = -1) const {
    size_t n = 0;
    for (size_t i = from; i < rx.size(); ++i) {
      if (rx[i].msg.kind != kind || rx[i].source != kBoardId) continue;
      if (node >= 0 && kind == bus::Kind::kStepTelemetry && rx[i].msg.step_telemetry.node != node) continue;
      ++n;
    }
    return n;
  }

  // Sends a frame from the "other" port (another board, or a forged echo).
  void inject(const bus::CanFrame& f) { ASSERT_TRUE(bus_->send(other_port, f)); }
  // Sends a one-frame broadcast as board `source` would, from the other port.
  template <typename Message>
  void inject_from(uint8_t source, const Message& msg) {
    bus::CanFrame storage[4];
    bus::TxQueue q;
    ASSERT_TRUE(q.init(storage, 4));
    bus::Sender sender;
    ASSERT_TRUE(sender.init(&q, source));
    ASSERT_TRUE(bus::send(sender, 0U, msg));
    ASSERT_EQ(q.size(), 1U);
    inject(*q.peek());
  }

  boardlink::ConfigStore* store_;
  uint8_t tentacles_;
  bool virtual_inputs_;
  std::unique_ptr<cbla::simbus::SimBus> bus_;
  int host_port = -1, board_port = -1, other_port = -1;
  std::vector<bus::CanFrame> host_tx = std::vector<bus::CanFrame>(256);
  bus::TxQueue host_q;
  bus::Sender host_sender;
  std::vector<bus::RxSlot> host_slots = std::vector<bus::RxSlot>(16);
  bus::Reassembler host_rx;
  std::unique_ptr<EnvHal> hal;
  std::unique_ptr<board::Board> board;
  std::unique_ptr<BoardLink> link;
  LoadResult load = LoadResult::kNoStore;
  std::vector<Received> rx;
  size_t seen_ = 0;
  uint32_t host_decode_failures = 0;
};

float value_of(const cbla_ConfigReply& r, cbla::ParamId id) {
  for (pb_size_t i = 0; i < r.values_count; ++i) {
    if (r.values[i].id == static_cast<uint8_t>(id)) return r.values[i].value;
  }
  ADD_FAILURE() << "param " << static_cast<int>(id) << " missing from reply";
  return NAN;
}

uint8_t pid(cbla::ParamId id) { return static_cast<uint8_t>(id); }

// ------------------------------------------------------------------ config

TEST(BoardLink, ConfigGetReturnsTheDefaults) {
  MemoryConfigStore store;
  Rig rig(&store);
  EXPECT_EQ(rig.load, LoadResult::kMissing);
  EXPECT_EQ(rig.link->counters().store_faults, 0U) << "a blank store on first boot is not a fault";
  EXPECT_GT(store.size(), 0U) << "first boot writes the defaults";
  for (uint8_t node = 0; node < board::kNodesPerBoard; ++node) {
    const cbla_ConfigReply r = rig.get(node);
    EXPECT_TRUE(r.accepted);
    EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OK);
    EXPECT_EQ(r.node, node);
    ASSERT_EQ(r.values_count, cbla::kParamCount);
    const cbla::EngineParams def =
        node == 0 ? cbla::EngineParams::protocell_defaults() : cbla::EngineParams::tentacle_defaults();
    for (pb_size_t i = 0; i < r.values_count; ++i) {
      float want = 0.0f;
      ASSERT_TRUE(cbla::param_get(def, static_cast<cbla::ParamId>(r.values[i].id), &want));
      EXPECT_EQ(r.values[i].value, want) << "param " << int(r.values[i].id);
    }
    EXPECT_EQ(r.telemetry_decimation, node == 0 ? 10U : 1U);
    EXPECT_EQ(r.config_version, rig.board->config_version());
  }
}

TEST(BoardLink, ConfigSetOfTwoValuesIsApplied) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(500000);
  const uint32_t v0 = rig.board->config_version();
  const uint32_t saves0 = store.saves;
  // epsilon_max = 0.04 comes first and is below the old epsilon_min (0.05):
  // valid only together with the new epsilon_min. All-or-none judges the
  // whole set, not the order of its values.
  const cbla_ConfigReply r =
      rig.set(0, {{pid(cbla::ParamId::kEpsilonMax), 0.04f}, {pid(cbla::ParamId::kEpsilonMin), 0.03f}});
  EXPECT_TRUE(r.accepted) << r.reason_text;
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OK);
  EXPECT_EQ(value_of(r, cbla::ParamId::kEpsilonMax), 0.04f);
  EXPECT_EQ(value_of(r, cbla::ParamId::kEpsilonMin), 0.03f);
  EXPECT_EQ(rig.board->engine(0)->params().epsilon_max, 0.04f);
  EXPECT_EQ(rig.board->engine(0)->params().epsilon_min, 0.03f);
  EXPECT_GT(r.config_version, v0);
  EXPECT_EQ(r.config_version, rig.board->config_version());
  EXPECT_EQ(store.saves, saves0 + 1U);
  // Other nodes untouched.
  EXPECT_EQ(rig.board->engine(1)->params().epsilon_max, cbla::EngineParams::tentacle_defaults().epsilon_max);
  const cbla_ConfigReply g = rig.get(0);
  EXPECT_EQ(value_of(g, cbla::ParamId::kEpsilonMin), 0.03f);
}

TEST(BoardLink, OneOutOfRangeValueRejectsTheWholeSet) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(200000);
  const cbla::EngineParams before = rig.board->engine(1)->params();
  const uint32_t v0 = rig.board->config_version();
  const uint32_t saves0 = store.saves;
  const cbla_ConfigReply r =
      rig.set(1, {{pid(cbla::ParamId::kRidge), 0.5f}, {pid(cbla::ParamId::kSplitThreshold), 1.0f}});
  EXPECT_FALSE(r.accepted);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE);
  EXPECT_EQ(r.param, pid(cbla::ParamId::kSplitThreshold));
  EXPECT_STREQ(r.reason_text, cbla::describe(cbla::ParamError::kSplitThreshold));
  const cbla::EngineParams after = rig.board->engine(1)->params();
  EXPECT_EQ(after.ridge, before.ridge);  // the valid value was not applied either
  EXPECT_EQ(after.split_threshold, before.split_threshold);
  EXPECT_EQ(std::memcmp(&after, &before, sizeof(after)), 0);
  EXPECT_EQ(rig.board->config_version(), v0);
  EXPECT_EQ(r.config_version, v0);
  EXPECT_EQ(value_of(r, cbla::ParamId::kRidge), before.ridge);  // reply shows the values in force
  EXPECT_EQ(store.saves, saves0);
}

TEST(BoardLink, ASetInvalidAsAWholeIsRejectedWhateverTheOrder) {
  MemoryConfigStore store;
  Rig rig(&store);
  const cbla::EngineParams before = rig.board->engine(0)->params();
  // Each value alone would be fine; together epsilon_min > epsilon_max.
  const cbla_ConfigReply r =
      rig.set(0, {{pid(cbla::ParamId::kEpsilonMin), 0.5f}, {pid(cbla::ParamId::kEpsilonMax), 0.4f}});
  EXPECT_FALSE(r.accepted);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE);
  EXPECT_TRUE(r.param == pid(cbla::ParamId::kEpsilonMin) || r.param == pid(cbla::ParamId::kEpsilonMax));
  EXPECT_STREQ(r.reason_text, cbla::describe(cbla::ParamError::kEpsilonRange));
  const cbla::EngineParams after = rig.board->engine(0)->params();
  EXPECT_EQ(std::memcmp(&after, &before, sizeof(after)), 0);
  // Telemetry rate for a node that does not exist changes nothing either.
  EXPECT_EQ(rig.set_rate(7, 3).reason, cbla_ReasonCode_REASON_UNKNOWN_NODE);
  for (uint8_t n = 0; n < 4; ++n) EXPECT_EQ(rig.link->decimation(n), n == 0 ? 10U : 1U);
}

// Every refusal the engine can give arrives whole: for every parameter a
// value outside its own range, and every rule between parameters and every
// capacity, on a Protocell and a Tentacle; each reply's reason_text is the
// engine's text to the last byte (it was cut at 48 bytes:
// "split_lock_steps must be an integer in [0, 60000" lost its bracket).
TEST(BoardLink, EveryRefusalTextArrivesWhole) {
  MemoryConfigStore store;
  Rig rig(&store);
  bool seen[static_cast<uint8_t>(cbla::kLastParamError) + 1U] = {};
  const auto refused = [&](uint8_t node, std::vector<std::pair<uint8_t, float>> values) {
    const cbla::Engine* e = rig.board->engine(node);
    ASSERT_NE(e, nullptr);
    cbla::EngineParams trial = e->params();
    cbla::ParamError want = cbla::ParamError::kOk;
    for (const auto& [id, v] : values) {
      bool known = false;
      want = cbla::param_write(trial, static_cast<cbla::ParamId>(id), v, &known);
      ASSERT_TRUE(known);
      if (want != cbla::ParamError::kOk) break;
    }
    if (want == cbla::ParamError::kOk) want = e->check(trial);
    ASSERT_NE(want, cbla::ParamError::kOk) << "node " << int(node) << " param " << int(values[0].first);
    const cbla_ConfigReply r = rig.set(node, values);
    const char* text = cbla::describe(want);
    EXPECT_FALSE(r.accepted);
    EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE);
    EXPECT_STREQ(r.reason_text, text) << std::strlen(text) << " bytes sent into a field of " << sizeof(r.reason_text);
    EXPECT_LE(std::strlen(text), cbla::kMaxReasonLength);
    seen[static_cast<uint8_t>(want)] = true;
  };
  for (uint8_t node : {uint8_t{0}, uint8_t{1}}) {
    for (const cbla::ParamRow& row : cbla::kParamRows) {
      // Outside its own range, or not a number where it has none.
      const float bad = row.has_max   ? row.max + (row.type == cbla::ParamType::kReal ? 1.0f + row.max : 1.0f)
                        : row.has_min ? row.min - 1.0f
                                      : NAN;
      refused(node, {{pid(row.id), bad}});
      if (row.type == cbla::ParamType::kInteger) refused(node, {{pid(row.id), row.min + 0.5f}});  // not whole
    }
    refused(node, {{pid(cbla::ParamId::kEpsilonMin), 0.6f}, {pid(cbla::ParamId::kEpsilonMax), 0.5f}});
    refused(node, {{pid(cbla::ParamId::kEpsilonValueLow), 5.0f}, {pid(cbla::ParamId::kEpsilonValueHigh), 5.0f}});
    refused(node, {{pid(cbla::ParamId::kIdleEnterThreshold), 50.0f}, {pid(cbla::ParamId::kIdleExitThreshold), 40.0f}});
    refused(node, {{pid(cbla::ParamId::kKgaWindow), 16.0f}});  // in the schema, above the rings
    refused(node, {{pid(cbla::ParamId::kKgaDelay), 48.0f}});
  }
  for (uint8_t e = 1U; e <= static_cast<uint8_t>(cbla::kLastParamError); ++e) {
    EXPECT_TRUE(seen[e]) << "refusal " << int(e) << " (" << cbla::describe(static_cast<cbla::ParamError>(e))
                         << ") was not produced";
  }
  // The service's own refusals.
  EXPECT_STREQ(rig.set(0, {{99U, 1.0f}}).reason_text, "unknown parameter");
  EXPECT_STREQ(rig.set(7, {}).reason_text, "no such node");
}

// Every text describe() has, the ones no request reaches included, fits.
TEST(BoardLink, EveryEngineReasonFitsTheReplyField) {
  for (uint16_t e = 0U; e <= 255U; ++e) {
    const char* text = cbla::describe(static_cast<cbla::ParamError>(e));
    ASSERT_NE(text, nullptr);
    EXPECT_LT(std::strlen(text), sizeof(cbla_ConfigReply{}.reason_text)) << text;
    EXPECT_LT(std::strlen(text), sizeof(cbla_InstallationReply{}.reason_text)) << text;
  }
}

TEST(BoardLink, UnknownNodeAndUnknownParamAreRejected) {
  MemoryConfigStore store;
  Rig rig(&store, /*tentacles=*/2);
  const uint32_t v0 = rig.board->config_version();
  for (uint8_t node : {uint8_t{3}, uint8_t{4}, uint8_t{200}}) {
    const cbla_ConfigReply g = rig.get(node);
    EXPECT_FALSE(g.accepted);
    EXPECT_EQ(g.reason, cbla_ReasonCode_REASON_UNKNOWN_NODE) << int(node);
    EXPECT_EQ(g.values_count, 0U);
    const cbla_ConfigReply s = rig.set(node, {{pid(cbla::ParamId::kRidge), 0.01f}});
    EXPECT_EQ(s.reason, cbla_ReasonCode_REASON_UNKNOWN_NODE);
  }
  const cbla::EngineParams before = rig.board->engine(0)->params();
  const uint8_t unknown = static_cast<uint8_t>(cbla::kParamCount + 1U);
  const cbla_ConfigReply p = rig.set(0, {{pid(cbla::ParamId::kRidge), 0.01f}, {unknown, 1.0f}});
  EXPECT_FALSE(p.accepted);
  EXPECT_EQ(p.reason, cbla_ReasonCode_REASON_UNKNOWN_PARAM);
  EXPECT_EQ(p.param, unknown);
  const cbla_ConfigReply z = rig.set(0, {{0, 1.0f}});
  EXPECT_EQ(z.reason, cbla_ReasonCode_REASON_UNKNOWN_PARAM);
  EXPECT_EQ(rig.board->engine(0)->params().ridge, before.ridge);
  EXPECT_EQ(rig.board->config_version(), v0);
  // Unknown node for a tree request: a ConfigReply instead of a dump.
  cbla_TreeRequest tr = cbla_TreeRequest_init_zero;
  tr.node = 3;
  rig.request(tr);
  cbla_ConfigReply t = cbla_ConfigReply_init_zero;
  ASSERT_TRUE(rig.await_reply(&t));
  EXPECT_EQ(t.reason, cbla_ReasonCode_REASON_UNKNOWN_NODE);
  EXPECT_EQ(rig.count(bus::Kind::kTreeRegion), 0U);
}

TEST(BoardLink, BroadcastRequestIsAnswered) {
  MemoryConfigStore store;
  Rig rig(&store);
  cbla_ConfigGet g = cbla_ConfigGet_init_zero;
  g.node = 2;
  rig.request(g, bus::kBroadcastId);
  cbla_ConfigReply r = cbla_ConfigReply_init_zero;
  ASSERT_TRUE(rig.await_reply(&r));
  EXPECT_TRUE(r.accepted);
  EXPECT_EQ(r.node, 2U);
  // A request for another board is not answered.
  rig.request(g, 9U);
  EXPECT_FALSE(rig.await_reply(&r, true, 300000));
}

TEST(BoardLink, VirtualInputsAreSetOverTheBusStoredAndKeptAcrossARestart) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(1000000);
  EXPECT_EQ(rig.board->engine(0)->spec().n_s, 3);
  EXPECT_EQ(rig.count(bus::Kind::kActivityShare), 0U);
  const cbla_ConfigReply r = rig.set(0, {{pid(cbla::ParamId::kVirtualInputs), 1.0f}});
  ASSERT_TRUE(r.accepted) << r.reason_text;
  EXPECT_EQ(value_of(r, cbla::ParamId::kVirtualInputs), 1.0f);
  EXPECT_EQ(rig.board->engine(0)->spec().n_s, 4);  // + neighbours_activity (board 9 is a neighbour)
  EXPECT_EQ(rig.board->engine(1)->spec().n_s, 5);  // the Tentacles keep theirs
  const cbla_ConfigReply bad = rig.set(0, {{pid(cbla::ParamId::kVirtualInputs), 0.5f}});
  EXPECT_FALSE(bad.accepted);
  EXPECT_EQ(bad.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE);
  const size_t from = rig.rx.size();
  rig.run(3000000);
  EXPECT_GE(rig.count(bus::Kind::kActivityShare, from), 2U);  // the board now shares its activity

  rig.boot();  // power cycle
  EXPECT_EQ(rig.load, LoadResult::kOk);
  EXPECT_TRUE(rig.board->engine(0)->params().virtual_inputs);
  EXPECT_EQ(rig.board->engine(0)->spec().n_s, 4);
  EXPECT_FALSE(rig.board->engine(1)->params().virtual_inputs);
  rig.run(1000000);
  EXPECT_EQ(rig.board->counters().engine_errors, 0U);
}

TEST(BoardLink, ConfigSurvivesARestart) {
  MemoryConfigStore store;
  Rig rig(&store);
  const cbla_ConfigReply r =
      rig.set(2, {{pid(cbla::ParamId::kRidge), 0.002f}, {pid(cbla::ParamId::kIdleWindow), 12.0f}});
  ASSERT_TRUE(r.accepted) << r.reason_text;
  ASSERT_TRUE(rig.set_rate(0, 4).accepted);
  rig.run(300000);

  rig.boot();  // power cycle: new Board and BoardLink, same store memory
  EXPECT_EQ(rig.load, LoadResult::kOk);
  EXPECT_EQ(rig.board->engine(2)->params().ridge, 0.002f);
  EXPECT_EQ(rig.board->engine(2)->params().idle_window, 12U);
  EXPECT_EQ(rig.board->engine(1)->params().ridge, cbla::EngineParams::tentacle_defaults().ridge);
  EXPECT_EQ(rig.link->decimation(0), 4U);
  EXPECT_EQ(rig.link->fault_flags(), 0U);
  const cbla_ConfigReply g = rig.get(2);
  EXPECT_EQ(value_of(g, cbla::ParamId::kRidge), 0.002f);
  EXPECT_EQ(value_of(g, cbla::ParamId::kIdleWindow), 12.0f);
  EXPECT_EQ(rig.get(0).telemetry_decimation, 4U);
}

TEST(BoardLink, CorruptStoreGivesDefaultsAndAFault) {
  MemoryConfigStore store;
  Rig rig(&store);
  ASSERT_TRUE(rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}}).accepted);
  ASSERT_GT(store.size(), 20U);
  store.bytes()[store.size() / 2] ^= 0x10U;  // one flipped bit in the params
  rig.boot();
  EXPECT_EQ(rig.load, LoadResult::kCorrupt);
  EXPECT_EQ(rig.board->engine(0)->params().ridge, cbla::EngineParams::protocell_defaults().ridge);
  EXPECT_EQ(rig.link->decimation(0), 10U);
  EXPECT_EQ(rig.link->counters().store_faults, 1U);
  const size_t from = rig.rx.size();
  rig.run(1500000);
  bool fault = false, flagged = false;
  for (size_t i = from; i < rig.rx.size(); ++i) {
    const bus::Message& m = rig.rx[i].msg;
    if (m.kind == bus::Kind::kFaultReport && m.fault_report.code == cbla_FaultCode_FAULT_CONFIG_CORRUPT) fault = true;
    if (m.kind == bus::Kind::kHeartbeat &&
        (m.heartbeat.fault_flags & (1U << cbla_FaultCode_FAULT_CONFIG_CORRUPT)) != 0U)
      flagged = true;
  }
  EXPECT_TRUE(fault);
  EXPECT_TRUE(flagged);
  // A truncated blob and a wrong layout version are corrupt too.
  boardlink::StoredLinkConfig c;
  uint8_t buf[boardlink::kBlobSize];
  size_t len = 0;
  ASSERT_TRUE(boardlink::encode_blob(c, buf, sizeof(buf), &len));
  EXPECT_EQ(boardlink::decode_blob(buf, len, &c), boardlink::BlobError::kOk);
  EXPECT_EQ(boardlink::decode_blob(buf, len - 1, &c), boardlink::BlobError::kCorrupt);
  EXPECT_EQ(boardlink::decode_blob(buf, 0, &c), boardlink::BlobError::kMissing);
  buf[2] = boardlink::kBlobVersion + 1U;
  EXPECT_EQ(boardlink::decode_blob(buf, len, &c), boardlink::BlobError::kCorrupt);
}

TEST(BoardLink, TheVirtualInputsByteOfAStoredConfigMustBeABool) {
  // virtual_inputs took the padding byte after idle_enabled: a stored
  // configuration from before it reads as off (zero-initialised padding), a
  // byte other than 0 / 1 is corrupt, never read as a bool.
  boardlink::StoredLinkConfig c;
  c.present[0] = true;
  c.params[0] = cbla::EngineParams::protocell_defaults();
  uint8_t good[boardlink::kBlobSize];
  size_t len = 0;
  ASSERT_TRUE(boardlink::encode_blob(c, good, sizeof(good), &len));
  // Node 0's params follow the 6-byte header and its 3-byte presence/decimation.
  const size_t at = boardlink::kBlobHeader + 3U + offsetof(cbla::EngineParams, virtual_inputs);
  for (const uint8_t raw : {uint8_t{0}, uint8_t{1}, uint8_t{2}, uint8_t{0xA5}}) {
    uint8_t buf[boardlink::kBlobSize];
    std::memcpy(buf, good, len);
    buf[at] = raw;
    const uint16_t crc = bus::crc16_add(bus::kCrcInitial, buf, len - 2U);  // a consistent blob
    buf[len - 2U] = static_cast<uint8_t>(crc >> 8);
    buf[len - 1U] = static_cast<uint8_t>(crc & 0xFFU);
    boardlink::StoredLinkConfig out;
    const boardlink::BlobError e = boardlink::decode_blob(buf, len, &out);
    if (raw <= 1U) {
      ASSERT_EQ(e, boardlink::BlobError::kOk) << int(raw);
      EXPECT_EQ(out.params[0].virtual_inputs, raw == 1U);
    } else {
      EXPECT_EQ(e, boardlink::BlobError::kCorrupt) << int(raw);
    }
  }
}

TEST(BoardLink, StoreWriteFailureRejectsAndKeepsTheOldConfig) {
  MemoryConfigStore store;
  Rig rig(&store);
  store.fail_writes = true;
  const float old = rig.board->engine(0)->params().ridge;
  const cbla_ConfigReply r = rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}});
  EXPECT_FALSE(r.accepted);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_STORAGE_ERROR);
  EXPECT_EQ(rig.board->engine(0)->params().ridge, old);
  EXPECT_EQ(value_of(r, cbla::ParamId::kRidge), old);
}

TEST(BoardLink, ARequestThatChangesNothingWritesNothing) {
  MemoryConfigStore store;
  Rig rig(&store);
  ASSERT_TRUE(rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}}).accepted);
  const uint32_t saves = store.saves;
  const uint32_t version = rig.board->config_version();
  // The same value again, an empty set, and the decimation in force: all
  // accepted, none rewrites the store or bumps the version.
  const cbla_ConfigReply same = rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}});
  EXPECT_TRUE(same.accepted);
  EXPECT_EQ(value_of(same, cbla::ParamId::kRidge), 0.02f);
  EXPECT_TRUE(rig.set(0, {}).accepted);
  EXPECT_TRUE(rig.set_rate(0, rig.link->decimation(0)).accepted);
  EXPECT_EQ(store.saves, saves);
  EXPECT_EQ(rig.board->config_version(), version);
  EXPECT_EQ(rig.link->counters().config_unchanged, 3U);
  // A real change still writes.
  EXPECT_TRUE(rig.set(0, {{pid(cbla::ParamId::kRidge), 0.03f}}).accepted);
  EXPECT_EQ(store.saves, saves + 1U);
}

TEST(BoardLink, HeartbeatReportsTheStoreWrites) {
  cbla_test::RamMedium medium(boardlink::slot_area_size(boardlink::kBlobSize));
  boardlink::TwoSlotStore store(&medium, 0U, boardlink::kBlobSize);
  Rig rig(&store);  // first boot writes the defaults: write 1
  ASSERT_TRUE(rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}}).accepted);
  ASSERT_TRUE(rig.set(1, {{pid(cbla::ParamId::kRidge), 0.02f}}).accepted);
  rig.boot();  // the count lives in the store, not in RAM
  const size_t from = rig.rx.size();
  rig.run(1500000);
  size_t heartbeats = 0;
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind != bus::Kind::kHeartbeat) continue;
    ++heartbeats;
    EXPECT_EQ(rig.rx[i].msg.heartbeat.store_writes, 3U);
  }
  EXPECT_GE(heartbeats, 1U);
}

TEST(BoardLink, UnreadableStoreIsCorruptNotMissing) {
  cbla_test::RamMedium medium(boardlink::slot_area_size(boardlink::kBlobSize));
  medium.bytes.assign(medium.bytes.size(), 0x00U);  // written, but no valid slot
  boardlink::TwoSlotStore store(&medium, 0U, boardlink::kBlobSize);
  Rig rig(&store);
  EXPECT_EQ(rig.load, LoadResult::kCorrupt);
  EXPECT_EQ(rig.link->counters().store_faults, 1U);
  EXPECT_NE(rig.link->fault_flags() & (1U << cbla_FaultCode_FAULT_CONFIG_CORRUPT), 0U);
}

// Power lost at every byte of the store write a ConfigSet causes: after the
// restart the board runs the configuration set before, never the defaults.
TEST(BoardLink, PowerCutDuringAConfigWriteKeepsThePreviousConfig) {
  cbla_test::RamMedium medium(boardlink::slot_area_size(boardlink::kBlobSize));
  boardlink::TwoSlotStore store(&medium, 0U, boardlink::kBlobSize);
  Rig rig(&store);
  ASSERT_TRUE(rig.set(0, {{pid(cbla::ParamId::kRidge), 0.02f}}).accepted);
  const std::vector<uint8_t> pristine = medium.bytes;
  const size_t total = boardlink::kBlobSize + boardlink::kSlotOverhead + 2U;
  for (size_t cut = 0; cut <= total; cut += (cut < 24 || cut + 24 > total) ? 1 : 7) {
    medium.bytes = pristine;
    medium.powered_off = false;
    medium.budget = static_cast<long>(cut);
    rig.boot();
    ASSERT_EQ(rig.load, LoadResult::kOk);
    (void)rig.set(0, {{pid(cbla::ParamId::kRidge), 0.05f}});  // power fails inside the write
    medium.powered_off = false;
    medium.budget = -1;
    rig.boot();
    EXPECT_EQ(rig.load, LoadResult::kOk) << "cut " << cut;
    const float ridge = rig.board->engine(0)->params().ridge;
    if (cut < total) {
      EXPECT_EQ(ridge, 0.02f) << "power lost after " << cut << " bytes";
    } else {
      EXPECT_EQ(ridge, 0.05f);
    }
  }
}

// ------------------------------------------------------------------ tree

TEST(BoardLink, TreeRequestReturnsEveryRegionAsTheEngineHasIt) {
  MemoryConfigStore store;
  Rig rig(&store);
  // Low thresholds: this environment's noise alone gives a mean error of ~9.
  ASSERT_TRUE(
      rig.set(0, {{pid(cbla::ParamId::kSplitThreshold), 20.0f}, {pid(cbla::ParamId::kSplitErrorThreshold), 2.0f}})
          .accepted);
  rig.run(60000000);  // a minute of board time: the Protocell tree splits
  const cbla::Engine* e = rig.board->engine(0);
  ASSERT_GT(e->tree().count(), 1U) << "environment should make the tree split";
  const size_t from = rig.rx.size();
  cbla_TreeRequest tr = cbla_TreeRequest_init_zero;
  tr.node = 0;
  rig.request(tr);
  rig.run(3000000, /*tick_board=*/false);  // frozen engine: the dump must equal the snapshot
  std::vector<cbla_TreeRegion> dump;
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind == bus::Kind::kTreeRegion) dump.push_back(rig.rx[i].msg.tree_region);
  }
  ASSERT_EQ(dump.size(), e->tree().count());
  std::vector<bool> seen(cbla::kMaxRegions, false);
  for (size_t i = 0; i < dump.size(); ++i) {
    const cbla_TreeRegion& m = dump[i];
    EXPECT_EQ(m.region_index, i);
    EXPECT_EQ(m.region_count, dump.size());
    EXPECT_EQ(m.dump_id, dump[0].dump_id);
    EXPECT_EQ(m.node, 0U);
    cbla::RegionSnapshot s;
    ASSERT_TRUE(e->snapshot(m.region_id, &s));
    EXPECT_FALSE(seen[m.region_id]);
    seen[m.region_id] = true;
    EXPECT_EQ(m.parent, s.parent);
    EXPECT_EQ(m.is_leaf, s.leaf);
    EXPECT_EQ(m.exemplar_count, s.exemplars);
    EXPECT_EQ(m.mean_error, s.mean_error);
    EXPECT_EQ(m.action_value, s.action_value);
    EXPECT_EQ(m.tau1, s.tau1);
    if (s.leaf) {
      ASSERT_EQ(m.coefficients_count, s.n_features * s.n_outputs);
      EXPECT_EQ(s.n_outputs, e->spec().n_s);
      EXPECT_EQ(s.n_features, e->spec().n_s + e->spec().n_m + 1);
      for (uint8_t o = 0; o < s.n_outputs; ++o)
        for (uint8_t f = 0; f < s.n_features; ++f)
          EXPECT_EQ(m.coefficients[o * s.n_features + f], s.weights[f * s.n_outputs + o]);
    } else {
      EXPECT_EQ(m.left, s.left);
      EXPECT_EQ(m.right, s.right);
      EXPECT_EQ(m.split_dim, s.split_dim);
      EXPECT_EQ(m.split_value, s.split_value);
      EXPECT_EQ(m.coefficients_count, 0U);
    }
    // Pre-order: a region's parent came earlier in the dump.
    if (i == 0)
      EXPECT_EQ(m.parent, cbla::kNoRegion);
    else
      EXPECT_TRUE(seen[m.parent]);
  }
  EXPECT_FALSE(rig.link->dump_in_progress());
  EXPECT_EQ(rig.host_decode_failures, 0U);
}

TEST(BoardLink, TreeDumpStartsOverWhenTheTreeSplitsMeanwhile) {
  MemoryConfigStore store;
  Rig rig(&store);
  ASSERT_TRUE(rig.set(0, {{pid(cbla::ParamId::kSplitThreshold), 30.0f},
                          {pid(cbla::ParamId::kSplitThresholdGrowth), 1.0f},
                          {pid(cbla::ParamId::kSplitErrorThreshold), 0.0f},
                          {pid(cbla::ParamId::kSplitQualityThreshold), 0.0f}})
                  .accepted);
  const cbla::Engine* e = rig.board->engine(0);
  // Grow the tree until its dump cannot fit in the TX queue at once (so the
  // dump is still going when the next split comes), leaving room to split.
  for (int i = 0; i < 80 && e->tree().count() < 9U; ++i) rig.run(500000);
  const uint32_t splits_before = e->tree().counters().splits;
  ASSERT_GE(e->tree().count(), 9U) << "steps " << e->steps() << " appends " << e->tree().counters().appends
                                   << " retractions " << e->tree().counters().retractions << " tau1 "
                                   << e->params().split_threshold;
  ASSERT_LT(e->tree().count(), e->tree().capacity()) << "room left to split during the dump";
  const size_t from = rig.rx.size();
  cbla_TreeRequest tr = cbla_TreeRequest_init_zero;
  tr.node = 0;
  rig.request(tr);
  rig.run(20000, /*tick_board=*/false);  // the request reaches the board, the dump starts
  ASSERT_TRUE(rig.link->dump_in_progress() || rig.link->counters().tree_regions > 0U);
  // A congested bus: the board keeps learning while nothing leaves its TX
  // queue, so the dump stalls and the tree splits under it.
  for (int i = 0; i < 300 && e->tree().counters().splits == splits_before; ++i) {
    rig.run(kTickUs, /*tick_board=*/true, /*link_tx=*/false);
  }
  ASSERT_GT(e->tree().counters().splits, splits_before) << "the environment should split the tree";
  rig.run(3000000, /*tick_board=*/false);  // drain with the engine frozen
  EXPECT_GE(rig.link->counters().tree_restarts, 1U);
  // The last dump is complete and has the tree's current shape.
  std::vector<cbla_TreeRegion> last;
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind != bus::Kind::kTreeRegion) continue;
    const cbla_TreeRegion& m = rig.rx[i].msg.tree_region;
    if (!last.empty() && m.dump_id != last[0].dump_id) last.clear();
    last.push_back(m);
  }
  ASSERT_EQ(last.size(), e->tree().count());
  for (size_t i = 0; i < last.size(); ++i) {
    cbla::RegionSnapshot snap;
    ASSERT_TRUE(e->snapshot(last[i].region_id, &snap));
    EXPECT_EQ(last[i].region_index, i);
    EXPECT_EQ(last[i].is_leaf, snap.leaf);
    EXPECT_EQ(last[i].parent, snap.parent);
  }
}

// ------------------------------------------------------------------ publishing

TEST(BoardLink, TelemetryDecimationFollowsTelemetryRate) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(1000000);
  size_t from = rig.rx.size();
  rig.run(10000000);  // 10 s = 200 Protocell steps
  EXPECT_NEAR(static_cast<double>(rig.count(bus::Kind::kStepTelemetry, from, 0)), 20.0, 1.0);
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind == bus::Kind::kStepTelemetry && rig.rx[i].msg.step_telemetry.node == 0) {
      EXPECT_EQ(rig.rx[i].msg.step_telemetry.step % 10U, 0U);
    }
  }
  cbla_ConfigReply r = rig.set_rate(0, 2);
  EXPECT_TRUE(r.accepted);
  EXPECT_EQ(r.telemetry_decimation, 2U);
  from = rig.rx.size();
  rig.run(10000000);
  EXPECT_NEAR(static_cast<double>(rig.count(bus::Kind::kStepTelemetry, from, 0)), 100.0, 1.0);
  // Tentacles: every step by default (12.5 s period), off after node 255 / 0.
  const size_t tentacle_msgs = rig.count(bus::Kind::kStepTelemetry, 0, 1);
  EXPECT_GE(tentacle_msgs, 1U);
  EXPECT_TRUE(rig.set_rate(bus::kWholeBoard, 0).accepted);
  from = rig.rx.size();
  rig.run(30000000);
  EXPECT_EQ(rig.count(bus::Kind::kStepTelemetry, from), 0U);
  EXPECT_GT(rig.count(bus::Kind::kIrShare, from), 500U);  // IR shares go on regardless
}

TEST(BoardLink, HeartbeatCarriesTheControllerErrorCounters) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(1500000);
  ASSERT_GE(rig.count(bus::Kind::kHeartbeat, 0), 1U);
  for (size_t i = 0; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind != bus::Kind::kHeartbeat) continue;
    EXPECT_EQ(rig.rx[i].msg.heartbeat.can_tx_error_count, 0U);  // nothing reported yet
  }
  rig.link->note_controller_errors(96U, 300U);  // REC beyond the 8-bit counter: clamped
  const size_t from = rig.rx.size();
  rig.run(1100000);
  ASSERT_GE(rig.count(bus::Kind::kHeartbeat, from), 1U);
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind != bus::Kind::kHeartbeat) continue;
    EXPECT_EQ(rig.rx[i].msg.heartbeat.can_tx_error_count, 96U);
    EXPECT_EQ(rig.rx[i].msg.heartbeat.can_rx_error_count, 255U);
  }
}

TEST(BoardLink, HeartbeatOncePerSecondOfBoardTime) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(500000);
  const size_t from = rig.rx.size();
  rig.run(10000000);
  EXPECT_EQ(rig.count(bus::Kind::kHeartbeat, from), 10U);
  uint32_t last = 0;
  for (size_t i = from; i < rig.rx.size(); ++i) {
    if (rig.rx[i].msg.kind != bus::Kind::kHeartbeat) continue;
    const cbla_Heartbeat& h = rig.rx[i].msg.heartbeat;
    EXPECT_GE(h.uptime_s, last);
    last = h.uptime_s;
    ASSERT_EQ(h.engine_mode_count, 4U);
    for (uint8_t n = 0; n < 4; ++n) EXPECT_NE(h.engine_mode[n], cbla_EngineMode_ENGINE_ABSENT);
    EXPECT_EQ(h.config_version, rig.board->config_version());
  }
  EXPECT_EQ(last, 10U);
  // IrShare at the Protocell rate (20 Hz).
  EXPECT_NEAR(static_cast<double>(rig.count(bus::Kind::kIrShare, from)), 200.0, 1.0);
}

TEST(BoardLink, RemoteIrReachesTheBoardAndOwnEchoesAreIgnored) {
  MemoryConfigStore store;
  Rig rig(&store);
  rig.run(200000);
  // An IrShare from neighbour board 9.
  cbla_IrShare ir = cbla_IrShare_init_zero;
  ir.value = 3000;
  rig.inject_from(9U, ir);
  rig.run(20000, false);
  bool stale = true;
  EXPECT_FLOAT_EQ(rig.board->neighbours_ir(rig.hal->t_us, 100.0f, &stale), 3000.0f);
  EXPECT_FALSE(stale);
  EXPECT_EQ(rig.link->counters().remote_ir, 1U);
  // A frame carrying our own source id (self-reception): dropped before the board.
  ir.value = 10;
  rig.inject_from(kBoardId, ir);
  const uint32_t ignored0 = rig.board->counters().remote_ir_ignored;
  rig.run(20000, false);
  EXPECT_EQ(rig.link->counters().own_echoes, 1U);
  EXPECT_EQ(rig.link->counters().remote_ir, 1U);
  EXPECT_EQ(rig.board->counters().remote_ir_ignored, ignored0);
  EXPECT_FLOAT_EQ(rig.board->neighbours_ir(rig.hal->t_us, 100.0f, &stale), 3000.0f);
}

TEST(BoardLink, ActivityIsSharedOncePerSecondOnlyWithVirtualInputs) {
  for (const bool vi : {false, true}) {
    MemoryConfigStore store;
    Rig rig(&store, board::kTentacles, false, vi);
    rig.run(30000000);  // the engines act
    // Board frozen: its activity stands still, so every share must carry it.
    const size_t from = rig.rx.size();
    rig.run(5000000, false);
    size_t shares = 0;
    for (size_t i = from; i < rig.rx.size(); ++i) {
      if (rig.rx[i].msg.kind != bus::Kind::kActivityShare) continue;
      EXPECT_EQ(rig.rx[i].msg.activity_share.value, rig.board->activity());
      EXPECT_EQ(rig.rx[i].destination, 0U);
      ++shares;
    }
    EXPECT_EQ(shares, vi ? 5U : 0U) << "virtual inputs " << vi;
    EXPECT_EQ(rig.link->counters().activity_sent, vi ? 36U : 0U);  // at once on attach, then 1 Hz
    EXPECT_EQ(rig.host_decode_failures, 0U);
  }
}

TEST(BoardLink, NeighboursActivityReachesTheBoardAndAgesOut) {
  MemoryConfigStore store;
  Rig rig(&store, board::kTentacles, false, true);
  rig.run(200000);
  cbla_ActivityShare a = cbla_ActivityShare_init_zero;
  a.value = 77;
  rig.inject_from(9U, a);
  rig.run(20000, false);
  bool stale = true;
  EXPECT_FLOAT_EQ(rig.board->neighbours_activity(rig.hal->t_us, &stale), 77.0f);
  EXPECT_FALSE(stale);
  EXPECT_EQ(rig.link->counters().remote_activity, 1U);
  // After the timeout (3.5 s) the board's own activity stands in.
  rig.run(3600000, false);
  EXPECT_FLOAT_EQ(rig.board->neighbours_activity(rig.hal->t_us, &stale), static_cast<float>(rig.board->activity()));
  EXPECT_TRUE(stale);
  // A payload above one byte is refused by the decoder, never clamped: the
  // board's value stays what it was.
  const uint8_t over[] = {0x08, 0x80, 0x02};  // value 256
  bus::CanFrame f;
  f.id = (3U << bus::kPriorityShift) | (static_cast<uint32_t>(bus::Kind::kActivityShare) << bus::kKindShift) |
         (9U << bus::kSourceShift);
  f.len = 4U;
  std::memcpy(f.data, over, 3U);
  f.data[3] = static_cast<uint8_t>(bus::kTailStart | bus::kTailEnd | bus::kTailToggle | 1U);
  rig.inject(f);
  rig.run(20000, false);
  EXPECT_EQ(rig.link->counters().remote_activity, 1U);
  (void)rig.board->neighbours_activity(rig.hal->t_us, &stale);
  EXPECT_TRUE(stale);
}

TEST(BoardLink, GarbageFramesAreCountedNeverCrash) {
  MemoryConfigStore store;
  Rig rig(&store);
  cbla::Prng prng(7);
  for (int i = 0; i < 3000; ++i) {
    bus::CanFrame f;
    // Requests to this board and random ids, random data.
    const bool targeted = prng.below(2) == 0;
    const uint32_t kinds[] = {2, 3, 4, 7, 0};
    f.id = targeted ? ((2u << 26) | (kinds[prng.below(5)] << 20) | (uint32_t(kBoardId) << 13) | (9u << 6))
                    : (prng.next_u32() & bus::kExtendedIdMask);
    f.len = static_cast<uint8_t>(1 + prng.below(8));
    for (uint8_t k = 0; k < f.len; ++k) f.data[k] = static_cast<uint8_t>(prng.next_u32());
    rig.link->on_frame(f, rig.hal->t_us);
    if (i % 50 == 0) rig.run(10000);
  }
  rig.run(500000);
  EXPECT_GT(rig.link->rx_counters().dropped() + rig.link->counters().rx_filtered, 0U);
  // Still answers.
  EXPECT_TRUE(rig.get(0).accepted);
}

// ------------------------------------------------------------ installation

// Runs until an InstallationReply from the board arrives.
bool await_installation(Rig& rig, cbla_InstallationReply* out) {
  for (uint64_t waited = 0; waited < 2000000U; waited += kTickUs) {
    for (size_t i = rig.seen_; i < rig.rx.size(); ++i) {
      if (rig.rx[i].msg.kind == bus::Kind::kInstallationReply && rig.rx[i].source == kBoardId) {
        *out = rig.rx[i].msg.installation_reply;
        rig.seen_ = i + 1;
        return true;
      }
    }
    rig.seen_ = rig.rx.size();
    rig.run(kTickUs);
  }
  return false;
}

cbla_InstallationSet installation(uint8_t id, std::vector<uint8_t> neighbours, uint8_t tentacles = 3U,
                                  const char* name = "row") {
  cbla_InstallationSet m = cbla_InstallationSet_init_zero;
  m.board_id = id;
  m.protocell = true;
  m.tentacles = tentacles;
  for (uint8_t n : neighbours) m.neighbours[m.neighbours_count++] = n;
  m.seed = 77U;
  std::strncpy(m.name, name, sizeof(m.name) - 1U);
  return m;
}

cbla_InstallationReply send_installation(Rig& rig, const cbla_InstallationSet& m, uint8_t dest = kBoardId) {
  rig.request(m, dest);
  cbla_InstallationReply r = cbla_InstallationReply_init_zero;
  EXPECT_TRUE(await_installation(rig, &r));
  return r;
}

TEST(BoardLinkInstallation, SetIsStoredForTheNextStartAndAnUnchangedSetWritesNothing) {
  MemoryConfigStore store;
  Rig rig(&store, 2U);
  // Before commissioning a board reports what it runs, and nothing needs a restart.
  rig.request(cbla_InstallationGet{});
  cbla_InstallationReply r = cbla_InstallationReply_init_zero;
  ASSERT_TRUE(await_installation(rig, &r));
  EXPECT_EQ(r.board_id, kBoardId);
  EXPECT_EQ(r.tentacles, 2U);
  ASSERT_EQ(r.neighbours_count, 1U);
  EXPECT_EQ(r.neighbours[0], 9U);
  EXPECT_FALSE(r.restart_needed);

  r = send_installation(rig, installation(kBoardId, {4, 6}, 3U, "north-5"));
  ASSERT_TRUE(r.accepted) << r.reason_text;
  EXPECT_TRUE(r.restart_needed);  // two neighbours and three Tentacles from the next start
  EXPECT_EQ(r.neighbours_count, 2U);
  EXPECT_STREQ(r.name, "north-5");
  EXPECT_EQ(rig.board->config().tentacles, 2U);  // the running board is untouched
  const uint32_t writes = store.writes();
  boardlink::Installation in;
  ASSERT_TRUE(boardlink::load_installation(&store, &in));
  EXPECT_EQ(in.tentacles, 3U);
  EXPECT_EQ(in.neighbour_count, 2U);
  EXPECT_EQ(in.neighbours[1], 6U);
  EXPECT_EQ(in.seed, 77U);
  EXPECT_STREQ(in.name, "north-5");

  r = send_installation(rig, installation(kBoardId, {4, 6}, 3U, "north-5"));
  EXPECT_TRUE(r.accepted);
  EXPECT_EQ(store.writes(), writes);  // unchanged: no write
  EXPECT_EQ(rig.link->counters().config_unchanged, 1U);

  // After a restart that applies it, the board runs what is stored.
  board::BoardConfig cfg;
  boardlink::apply_installation(in, &cfg);
  EXPECT_EQ(cfg.neighbour_count, 2U);
  EXPECT_EQ(cfg.tentacles, 3U);
  EXPECT_EQ(cfg.seed, 77U);
  rig.boot();  // the Rig's boot keeps its own identity: the stored one is still reported, restart_needed too
  rig.request(cbla_InstallationGet{});
  ASSERT_TRUE(await_installation(rig, &r));
  EXPECT_STREQ(r.name, "north-5");
  EXPECT_TRUE(r.restart_needed);
}

TEST(BoardLinkInstallation, BadSettingsAreRefusedAndNothingIsStored) {
  MemoryConfigStore store;
  Rig rig(&store);
  const uint32_t writes = store.writes();  // the first boot's defaults
  const auto refused = [&](const cbla_InstallationSet& m, const char* what) {
    const cbla_InstallationReply r = send_installation(rig, m);
    EXPECT_FALSE(r.accepted) << what;
    EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE) << what;
    EXPECT_STRNE(r.reason_text, "") << what;
  };
  refused(installation(kBoardId, {kBoardId}), "own id as neighbour");
  refused(installation(kBoardId, {4, 4}), "neighbour twice");
  refused(installation(kBoardId, {200}), "neighbour id above 127");
  refused(installation(kBoardId, {}, 4U), "four tentacles");
  cbla_InstallationSet none = installation(kBoardId, {}, 0U);
  none.protocell = false;
  refused(none, "no node at all");
  refused(installation(kBoardId, {}, 3U, "tab\there"), "control character in the name");
  boardlink::Installation in;
  EXPECT_FALSE(boardlink::load_installation(&store, &in));
  EXPECT_EQ(store.writes(), writes);
}

TEST(BoardLinkInstallation, AnIdChangeNeedsTheTokenAndIsNeverBroadcastNorToAnIdInUse) {
  MemoryConfigStore store;
  Rig rig(&store);
  // Sent to every board: refused whatever it carries.
  cbla_InstallationReply r = send_installation(rig, installation(12U, {}), 0U);
  EXPECT_FALSE(r.accepted);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_OUT_OF_RANGE);
  // To this board: the first try asks for confirmation.
  r = send_installation(rig, installation(12U, {}));
  ASSERT_EQ(r.reason, cbla_ReasonCode_REASON_CONFIRM_NEEDED);
  const uint32_t token = r.confirm_token;
  EXPECT_NE(token, 0U);
  EXPECT_EQ(r.board_id, kBoardId);  // nothing stored yet
  // A wrong token, or the token for another id, is not a confirmation.
  cbla_InstallationSet m = installation(12U, {});
  m.confirm = token + 1U;
  r = send_installation(rig, m);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_CONFIRM_NEEDED);
  const uint32_t token2 = r.confirm_token;
  cbla_InstallationSet other = installation(13U, {});
  other.confirm = token2;
  r = send_installation(rig, other);
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_CONFIRM_NEEDED);
  const uint32_t token3 = r.confirm_token;
  boardlink::Installation in;
  EXPECT_FALSE(boardlink::load_installation(&store, &in));
  // The same set with the board's last token: stored, for the next start.
  other.confirm = token3;
  r = send_installation(rig, other);
  ASSERT_TRUE(r.accepted) << r.reason_text;
  EXPECT_EQ(r.board_id, 13U);
  EXPECT_TRUE(r.restart_needed);
  ASSERT_TRUE(boardlink::load_installation(&store, &in));
  EXPECT_EQ(in.board_id, 13U);
  EXPECT_EQ(rig.link->node_id(), kBoardId);  // it still answers as itself until it restarts

  // An id heard on the bus (board 9's IrShare) is refused at once.
  cbla_IrShare ir = cbla_IrShare_init_zero;
  ir.value = 100;
  rig.inject_from(9U, ir);
  rig.run(20000);
  r = send_installation(rig, installation(9U, {}));
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_ID_IN_USE);
  // ...and so is the requester's own id.
  r = send_installation(rig, installation(kHostId, {}));
  EXPECT_EQ(r.reason, cbla_ReasonCode_REASON_ID_IN_USE);
  ASSERT_TRUE(boardlink::load_installation(&store, &in));
  EXPECT_EQ(in.board_id, 13U);
}

TEST(BoardLinkInstallation, BlobKeepsTheInstallationAndAVersion1BlobStillReads) {
  boardlink::StoredLinkConfig c;
  c.has_installation = true;
  c.installation.board_id = 17U;
  c.installation.tentacles = 1U;
  c.installation.neighbour_count = 2U;
  c.installation.neighbours[0] = 16U;
  c.installation.neighbours[1] = 18U;
  c.installation.seed = 0xDEADBEEFU;
  std::memcpy(c.installation.name, "sixteen-chars-ok", 17U);  // 16 bytes and the NUL
  uint8_t buf[boardlink::kBlobSize];
  size_t len = 0;
  ASSERT_TRUE(boardlink::encode_blob(c, buf, sizeof(buf), &len));
  boardlink::StoredLinkConfig back;
  ASSERT_EQ(boardlink::decode_blob(buf, len, &back), boardlink::BlobError::kOk);
  ASSERT_TRUE(back.has_installation);
  EXPECT_EQ(back.installation.seed, 0xDEADBEEFU);
  EXPECT_STREQ(back.installation.name, "sixteen-chars-ok");
  EXPECT_TRUE(boardlink::same_identity(back.installation, c.installation));
  // A stored installation that breaks the rules (own id as neighbour) is corrupt.
  boardlink::StoredLinkConfig bad = c;
  bad.installation.neighbours[0] = 17U;
  ASSERT_TRUE(boardlink::encode_blob(bad, buf, sizeof(buf), &len));
  EXPECT_EQ(boardlink::decode_blob(buf, len, &back), boardlink::BlobError::kCorrupt);
  // Version 1 (before commissioning): the same bytes without the installation section.
  ASSERT_TRUE(boardlink::encode_blob(boardlink::StoredLinkConfig{}, buf, sizeof(buf), &len));
  uint8_t v1[boardlink::kBlobSizeV1];
  std::memcpy(v1, buf, boardlink::kBlobSizeV1 - 2U);
  v1[2] = 1U;
  const uint16_t crc = bus::crc16_add(bus::kCrcInitial, v1, boardlink::kBlobSizeV1 - 2U);
  v1[boardlink::kBlobSizeV1 - 2U] = static_cast<uint8_t>(crc >> 8);
  v1[boardlink::kBlobSizeV1 - 1U] = static_cast<uint8_t>(crc & 0xFFU);
  ASSERT_EQ(boardlink::decode_blob(v1, sizeof(v1), &back), boardlink::BlobError::kOk);
  EXPECT_FALSE(back.has_installation);
}

}  // namespace

// R12: the gap rule for a neighbour's IrShare seq (0..255, +1 per share).
TEST(IrShareSeq, GapsAreCountedOnlyWhenTheTimeAllowsThem) {
  using boardlink::BoardLink;
  EXPECT_EQ(BoardLink::ir_seq_gap(10, 11, 50000U), 0);
  EXPECT_EQ(BoardLink::ir_seq_gap(10, 13, 150000U), 2);
  EXPECT_EQ(BoardLink::ir_seq_gap(254, 1, 150000U), 2);  // across the wrap
  // A bit flip made seq jump 64 within 50 ms: not 63 missed shares.
  EXPECT_EQ(BoardLink::ir_seq_gap(45, 110, 50000U), -1);
  EXPECT_EQ(BoardLink::ir_seq_gap(45, 45, 50000U), -1);    // a duplicate (seq went back)
  EXPECT_EQ(BoardLink::ir_seq_gap(200, 3, 1000000U), -1);  // silent 1 s: restarted
}
