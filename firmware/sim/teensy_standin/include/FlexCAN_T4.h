// Native stand-in of the part of FlexCAN_T4 (CAN0 of a Teensy 3.1) that
// firmware/src/main.cpp calls, written for this project. What the firmware
// relies on behaves as the library does on the MK20 (docs/firmware.md):
// - received frames go through the controller's 6-frame hardware RX FIFO
//   (a seventh overflows it: IFLAG1.BUF7I, the frame is lost) to the
//   library's interrupt handler, reached through _VectorsRam;
// - until events() has been called once, that handler calls the onReceive()
//   callback itself, inside the interrupt; from then on it queues the frame
//   in the RX ring (RX_SIZE_n frames; a full ring drops its oldest frame),
//   and each events() call hands one queued frame to the callback;
// - write(mb, msg) loads an idle TX mailbox at once (the controller sends
//   the lowest identifier among loaded mailboxes; a mailbox stays loaded
//   until its frame is acknowledged), else queues into the TX ring;
// - the interrupt handler keeps a history of ESR1 values (error()) and
//   clears ESR1's latched flags.
// The frames travel on the simulated bus (firmware/sim/simbus).
#pragma once
#include <stdint.h>

#include "Arduino.h"

typedef struct CAN_message_t {
  uint32_t id = 0;
  uint16_t timestamp = 0;
  uint8_t idhit = 0;
  struct {
    bool extended = 0;
    bool remote = 0;
    bool overrun = 0;
    bool reserved = 0;
  } flags;
  uint8_t len = 8;
  uint8_t buf[8] = {0};
  int8_t mb = 0;
  uint8_t bus = 0;
  bool seq = 0;
} CAN_message_t;

typedef struct CAN_error_t {
  char state[30] = "Idle";
  bool BIT1_ERR = 0;
  bool BIT0_ERR = 0;
  bool ACK_ERR = 0;
  bool CRC_ERR = 0;
  bool FRM_ERR = 0;
  bool STF_ERR = 0;
  bool TX_WRN = 0;
  bool RX_WRN = 0;
  char FLT_CONF[14] = {0};
  uint8_t RX_ERR_COUNTER = 0;
  uint8_t TX_ERR_COUNTER = 0;
  uint32_t ESR1 = 0;
  uint16_t ECR = 0;
} CAN_error_t;

typedef void (*_MB_ptr)(const CAN_message_t& msg);

typedef enum FLEXCAN_MAILBOX { MB0 = 0, MB8 = 8, MB15 = 15, FIFO = 99 } FLEXCAN_MAILBOX;

typedef enum CAN_DEV_TABLE { CAN0 = (uint32_t)0x40024000 } CAN_DEV_TABLE;
typedef enum FLEXCAN_RXQUEUE_TABLE { RX_SIZE_16 = 16, RX_SIZE_64 = 64, RX_SIZE_256 = 256 } FLEXCAN_RXQUEUE_TABLE;
typedef enum FLEXCAN_TXQUEUE_TABLE { TX_SIZE_16 = 16 } FLEXCAN_TXQUEUE_TABLE;

#define FLEXCAN_MB_CS_CODE(x) (((x)&0x0000000FU) << 24)
#define FLEXCAN_MB_CS_CODE_MASK (0x0F000000U)
#define FLEXCAN_MB_CODE_TX_INACTIVE (8)
#define FLEXCAN_MB_CODE_TX_ABORT (9)
#define FLEXCAN_MB_CODE_TX_ONCE (0x0C)
#define FLEXCAN_get_code(cs) ((static_cast<uint32_t>(cs) & FLEXCAN_MB_CS_CODE_MASK) >> 24)
#define FLEXCAN_IFLAG1_BUF5I (0x00000020U)
#define FLEXCAN_IFLAG1_BUF6I (0x00000040U)
#define FLEXCAN_IFLAG1_BUF7I (0x00000080U)

namespace teensy_standin {

constexpr uint8_t kFirstTxMailbox = 8U;  // MB0..7 belong to the RX FIFO once it is on
constexpr uint8_t kMailboxes = 16U;
constexpr uint8_t kHardwareFifoDepth = 6U;

// The controller (one, CAN0) as the library's code sees it: registers and
// mailboxes, the hardware FIFO. Implemented in standin.cpp on the simulated bus.
Reg32& can_mb_cs(uint8_t mb);
Reg32& can_esr1();
Reg32& can_iflag1();
uint32_t can_ecr();
void can_reset_controller();
void can_enable_fifo_interrupt(bool on, void (*isr)(void));
// Loads an idle TX mailbox (false if it is not idle).
bool can_load_mailbox(uint8_t mb, uint32_t id, bool extended, uint8_t len, const uint8_t* data);
// Pops the oldest frame of the hardware FIFO (false if empty).
bool can_fifo_pop(CAN_message_t* out);
// What the stand-in records about the library's use (bench.h reports it).
void note_callback_in_isr();
void note_ring_drop();
bool in_isr();

// The library's per-object state that does not depend on the template
// arguments, and its behaviour.
class FlexCanCore {
 public:
  void begin();
  void enable_fifo_interrupt(bool on);
  void on_receive(_MB_ptr handler) { handler_ = handler; }
  uint64_t events();
  int write(uint8_t mb, const CAN_message_t& msg);
  bool error(CAN_error_t* err);
  void interrupt();  // flexcan_interrupt(): the FIFO and the error history
  uint16_t ring_size() const { return ring_count_; }

  static constexpr uint16_t kRingCapacity = 256U;
  static constexpr uint16_t kErrorHistory = 16U;

 private:
  void queue_rx(const CAN_message_t& m);
  void callbacks(const CAN_message_t& m);

  _MB_ptr handler_ = nullptr;
  bool events_used_ = false;
  uint16_t ring_capacity_ = kRingCapacity;
  CAN_message_t ring_[kRingCapacity];
  uint16_t ring_head_ = 0U;
  uint16_t ring_count_ = 0U;
  uint32_t esr1_history_[kErrorHistory] = {};
  uint16_t ecr_history_[kErrorHistory] = {};
  uint16_t history_head_ = 0U;
  uint16_t history_count_ = 0U;
  uint32_t last_esr1_ = 0U;

 public:
  void set_ring_capacity(uint16_t n) { ring_capacity_ = n < kRingCapacity ? n : kRingCapacity; }
};

}  // namespace teensy_standin

template <CAN_DEV_TABLE _bus, FLEXCAN_RXQUEUE_TABLE _rxSize = RX_SIZE_16, FLEXCAN_TXQUEUE_TABLE _txSize = TX_SIZE_16>
class FlexCAN_T4 {
 public:
  FlexCAN_T4() { core_.set_ring_capacity(static_cast<uint16_t>(_rxSize)); }
  void begin() { core_.begin(); }
  void setBaudRate(uint32_t) {}
  void setMaxMB(uint8_t) {}
  void enableFIFO(bool = 1) {}
  void enableFIFOInterrupt(bool status = 1) { core_.enable_fifo_interrupt(status); }
  void onReceive(_MB_ptr handler) { core_.on_receive(handler); }
  uint64_t events() { return core_.events(); }
  int write(FLEXCAN_MAILBOX mb, const CAN_message_t& msg) { return core_.write(static_cast<uint8_t>(mb), msg); }
  bool error(CAN_error_t& err, bool /*printDetails*/) { return core_.error(&err); }

 private:
  teensy_standin::FlexCanCore core_;
};

#define FLEXCANb_MBn_CS(b, n) (teensy_standin::can_mb_cs(static_cast<uint8_t>(n)))
#define FLEXCANb_ESR1(b) (teensy_standin::can_esr1())
#define FLEXCANb_ECR(b) (teensy_standin::can_ecr())
#define FLEXCANb_IFLAG1(b) (teensy_standin::can_iflag1())

// Interrupt data output of the library, unfiltered (weak in FlexCAN_T4):
// called from the interrupt handler for every frame it takes from the FIFO.
void ext_output1(const CAN_message_t& msg);
