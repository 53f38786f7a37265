// The emulated board: runs a full cluster (cluster_env.cpp) under QEMU
// mps2-an386 with -icount, times every engine step with the FPGAIO counter,
// and prints one figure per line for tools/target.sh.
//
// Instruction counts: with `-icount shift=N` QEMU advances virtual time by
// 2^N ns per instruction and the FPGAIO COUNTER ticks at 25 MHz (40 ns), so
// instructions = ticks × 40 / 2^N. The script passes N = 0 (40 instructions
// per tick); calibrate() checks this against a loop of known length and the
// figures use the measured ratio.
#include <cstdint>

#include "board_env.h"
#include "cluster_env.h"
#include "semihost.h"
#include "stack_paint.h"

#ifndef ICOUNT_SHIFT
#define ICOUNT_SHIFT 0
#endif

namespace {

volatile uint32_t* const kFpgaioCounter = reinterpret_cast<volatile uint32_t*>(0x40028018U);

uint32_t ticks() { return *kFpgaioCounter; }

constexpr uint32_t kMaxTimed = 6000U;
constexpr uint32_t kMaxTentacleTimed = 3U * target::kTentacleStepsEach;
static_assert(kMaxTimed >= target::kProtocellSteps, "protocell timing buffer");

// Measurement buffers live in their own section (.bench, see sections.ld) so
// they are not counted as the board's RAM.
__attribute__((section(".bench"))) uint32_t protocell_ticks[kMaxTimed];
__attribute__((section(".bench"))) uint32_t tentacle_ticks[kMaxTentacleTimed];
uint32_t n_protocell = 0;
uint32_t n_tentacle = 0;
uint32_t split_max = 0;
uint32_t split_steps = 0;

void on_step(target::StepKind kind, uint32_t t, bool split) {
  if (kind == target::StepKind::kProtocell) {
    if (n_protocell < kMaxTimed) protocell_ticks[n_protocell++] = t;
  } else if (n_tentacle < kMaxTentacleTimed) {
    tentacle_ticks[n_tentacle++] = t;
  }
  if (split) {
    ++split_steps;
    if (t > split_max) split_max = t;
  }
}

// Insertion sort in place (at most 2000 entries, run once at the end).
void sort(uint32_t* v, uint32_t n) {
  for (uint32_t i = 1; i < n; ++i) {
    const uint32_t x = v[i];
    uint32_t j = i;
    while (j > 0 && v[j - 1] > x) {
      v[j] = v[j - 1];
      --j;
    }
    v[j] = x;
  }
}

// A loop of exactly 2 instructions per iteration (subs + bne), 1e6 times.
constexpr uint32_t kCalibrationInstructions = 2000000U;
uint32_t calibrate() {
  uint32_t n = kCalibrationInstructions / 2U;
  const uint32_t t0 = ticks();
  asm volatile(
      "1: subs %0, %0, #1\n"
      "   bne 1b\n"
      : "+r"(n)
      :
      : "cc");
  return ticks() - t0;
}

// Instructions per tick × 1000, from the calibration loop.
uint32_t milli_instr_per_tick = 0;
uint32_t to_instr(uint32_t t) {
  return static_cast<uint32_t>((static_cast<uint64_t>(t) * milli_instr_per_tick + 500U) / 1000U);
}

// Sorts tick counts in place and prints their median and maximum in instructions.
void print_spread(const char* median_key, const char* max_key, uint32_t* ticks, uint32_t n) {
  if (n == 0U) return;
  sort(ticks, n);
  semihost::line(median_key, to_instr(ticks[n / 2U]), "instructions");
  semihost::line(max_key, to_instr(ticks[n - 1U]), "instructions");
}

// The worst-tick figures, each key after `prefix` ("" or "vi_"); false when
// the run failed.
bool report_worst(const char* prefix, const target::WorstTickResult& w) {
  const auto line = [prefix](const char* key, uint32_t value, const char* unit) {
    semihost::write(prefix);
    if (unit == nullptr) {
      semihost::line(key, value);
    } else {
      semihost::line(key, value, unit);
    }
  };
  line("worst_tick_full_pools", w.full_pools, "engines");
  line("worst_tick_splitting_engines", w.splitting_engines, "engines");
  line("worst_tick_config_writes", w.config_writes, "writes");
  line("worst_tick_instr", to_instr(w.tick_instr), "instructions");
  line("worst_tick_after_instr_max", to_instr(w.max_instr), "instructions");
  line("worst_run_splits", w.splits, nullptr);
  semihost::write(prefix);
  semihost::write("worst_digest=");
  semihost::write_hex(w.digest);
  semihost::write("\n");
  if (!w.ok) {
    semihost::write("FAIL: the ");
    semihost::write(prefix);
    semihost::write("worst-tick run reported engine errors or could not send its requests\n");
  }
  return w.ok;
}
}  // namespace

int main() {
  const uint32_t cal_ticks = calibrate();
  if (cal_ticks == 0U) {
    semihost::write("FAIL: FPGAIO counter does not advance (run QEMU with -icount)\n");
    return 1;
  }
  milli_instr_per_tick = static_cast<uint32_t>(static_cast<uint64_t>(kCalibrationInstructions) * 1000U / cal_ticks);
  const uint32_t expected = (40U * 1000U) >> ICOUNT_SHIFT;
  semihost::line("calibration_ticks", cal_ticks);
  semihost::line("instr_per_tick_milli", milli_instr_per_tick);
  semihost::line("instr_per_tick_milli_expected", expected);

  target::StepProbe probe;
  probe.now = ticks;
  probe.on_step = on_step;
  const target::ClusterResult r = target::run_cluster(probe);

  semihost::line("protocell_steps", r.protocell_steps);
  semihost::line("tentacle_steps", r.tentacle_steps);
  semihost::line("splits", r.splits);
  semihost::line("retractions", r.retractions);
  semihost::line("split_steps", split_steps);
  semihost::line("idle_steps", r.idle_steps);
  semihost::line("protocell_regions", r.protocell_regions);
  print_spread("protocell_step_instr_median", "protocell_step_instr_max", protocell_ticks, n_protocell);
  print_spread("tentacle_step_instr_median", "tentacle_step_instr_max", tentacle_ticks, n_tentacle);
  semihost::line("split_step_instr_max", to_instr(split_max), "instructions");
  semihost::line("stack_size_bytes", stack_paint::size_bytes());
  semihost::write("digest=");
  semihost::write_hex(r.digest);
  semihost::write("\n");
  if (!r.ok) {
    semihost::write("FAIL: an engine call failed\n");
    return 1;
  }
  // The same engines inside the board application, on the emulated Hal:
  // whole Board::tick() calls that stepped an engine.
  n_protocell = n_tentacle = split_max = split_steps = 0U;
  const target::BoardResult b = target::run_board(probe);
  semihost::line("board_bytes", b.board_bytes);
  semihost::line("board_protocell_steps", b.protocell_steps);
  semihost::line("board_tentacle_steps", b.tentacle_steps);
  semihost::line("board_splits", b.splits);
  semihost::line("board_safety_clips", b.safety_clips);
  semihost::line("board_tx_frames", b.tx_frames);
  semihost::line("board_remote_ir", b.remote_ir);
  print_spread("board_protocell_tick_instr_median", "board_protocell_tick_instr_max", protocell_ticks, n_protocell);
  print_spread("board_tentacle_tick_instr_median", "board_tentacle_tick_instr_max", tentacle_ticks, n_tentacle);
  semihost::line("board_split_tick_instr_max", to_instr(split_max), "instructions");
  semihost::write("board_digest=");
  semihost::write_hex(b.digest);
  semihost::write("\n");
  if (!b.ok) {
    semihost::write("FAIL: the board application reported engine errors\n");
    return 1;
  }
  // The worst coincidence: every engine splitting a full pool in one tick,
  // with a configuration write in it.
  if (!report_worst("", target::run_worst_tick(probe))) return 1;
  // The board again with virtual inputs on (docs/engine.md): the longer
  // input vectors' step cost.
  n_protocell = n_tentacle = split_max = split_steps = 0U;
  const target::BoardResult v = target::run_board(probe, true);
  semihost::line("vi_board_protocell_steps", v.protocell_steps);
  semihost::line("vi_board_tentacle_steps", v.tentacle_steps);
  semihost::line("vi_board_splits", v.splits);
  print_spread("vi_board_protocell_tick_instr_median", "vi_board_protocell_tick_instr_max", protocell_ticks,
               n_protocell);
  print_spread("vi_board_tentacle_tick_instr_median", "vi_board_tentacle_tick_instr_max", tentacle_ticks, n_tentacle);
  semihost::line("vi_board_split_tick_instr_max", to_instr(split_max), "instructions");
  semihost::write("vi_board_digest=");
  semihost::write_hex(v.digest);
  semihost::write("\n");
  if (!v.ok) {
    semihost::write("FAIL: the board with virtual inputs reported engine errors\n");
    return 1;
  }
  // The worst coincidence again with virtual inputs on: every engine
  // splitting its (smaller) pool of longer exemplars in one round.
  if (!report_worst("vi_", target::run_worst_tick(probe, true))) return 1;
  // Deepest stack use over all runs.
  semihost::line("stack_high_water_bytes", stack_paint::high_water_bytes(), "B");
  return 0;
}
