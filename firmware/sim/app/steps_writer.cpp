#include "steps_writer.h"

#include <cstdio>

namespace cbla::sim {

namespace {

double seconds(uint64_t us) { return static_cast<double>(us) * 1e-6; }

// A column: its header name and how it prints its value (no separator).
struct Column {
  const char* name;
  void (*write)(std::FILE* f, const StepRow& row);
};

// A column printing one value of the step: `fmt` and `value` may use `row`,
// `ev` (the board's StepEvent) and `r` (the engine's StepRecord).
#define CBLA_STEP_COLUMN(name, fmt, value)                     \
  Column {                                                     \
    name, [](std::FILE* f, const StepRow& row) {               \
      [[maybe_unused]] const board::StepEvent& ev = row.ev;    \
      [[maybe_unused]] const cbla::StepRecord& r = *ev.record; \
      std::fprintf(f, fmt, value);                             \
    }                                                          \
  }

// The sensor inputs after the step, s0..s4; empty past the node's |S|.
template <uint8_t I>
void write_s(std::FILE* f, const StepRow& row) {
  const cbla::StepRecord& r = *row.ev.record;
  if (I < r.n_s) std::fprintf(f, "%.5g", static_cast<double>(r.s_next[I]));
}

const Column kColumns[] = {
    CBLA_STEP_COLUMN("t", "%.3f", seconds(ev.t_us)),
    CBLA_STEP_COLUMN("t_select", "%.3f", seconds(ev.t_select_us)),
    CBLA_STEP_COLUMN("board", "%u", row.board_id),
    CBLA_STEP_COLUMN("node", "%s", row.node_name),
    CBLA_STEP_COLUMN("step", "%u", static_cast<unsigned>(r.step)),
    CBLA_STEP_COLUMN("m0", "%.6g", static_cast<double>(r.m[0])),
    CBLA_STEP_COLUMN("applied_m", "%.6g", static_cast<double>(ev.applied_m)),
    CBLA_STEP_COLUMN("idle", "%d", r.idle ? 1 : 0),
    CBLA_STEP_COLUMN("region", "%u", static_cast<unsigned>(r.region)),
    CBLA_STEP_COLUMN("error", "%.5g", static_cast<double>(r.error)),
    CBLA_STEP_COLUMN("mean_error", "%.5g", static_cast<double>(r.mean_error)),
    CBLA_STEP_COLUMN("action_value", "%.5g", static_cast<double>(r.action_value)),
    CBLA_STEP_COLUMN("best_action_value", "%.5g", static_cast<double>(r.best_action_value)),
    CBLA_STEP_COLUMN("reward", "%.5g", static_cast<double>(r.reward)),
    CBLA_STEP_COLUMN("epsilon", "%.5g", static_cast<double>(r.epsilon)),
    CBLA_STEP_COLUMN("region_count", "%u", static_cast<unsigned>(r.region_count)),
    CBLA_STEP_COLUMN("explored", "%d", r.explored ? 1 : 0),
    CBLA_STEP_COLUMN("stale", "%d", ev.neighbours_stale ? 1 : 0),
    Column{"s0", write_s<0>},
    Column{"s1", write_s<1>},
    Column{"s2", write_s<2>},
    Column{"s3", write_s<3>},
    Column{"s4", write_s<4>},
};
#undef CBLA_STEP_COLUMN

}  // namespace

StepsWriter::StepsWriter(const std::string& path, uint32_t every) : file_(File::create(path)), every_(every) {
  const char* sep = "";
  for (const Column& c : kColumns) {
    std::fprintf(file_.get(), "%s%s", sep, c.name);
    sep = ",";
  }
  std::fputc('\n', file_.get());
}

void StepsWriter::write(const StepRow& row) {
  if (!file_ || row.ev.record->step % every_ != 0U) return;
  const char* sep = "";
  for (const Column& c : kColumns) {
    std::fputs(sep, file_.get());
    c.write(file_.get(), row);
    sep = ",";
  }
  std::fputc('\n', file_.get());
}

}  // namespace cbla::sim
