// BoardLink's configuration service: ConfigGet, ConfigSet (validated as a
// whole, applied, then persisted), TelemetryRate, their ConfigReply, and
// the stored blob.
#include "link/board_link.h"

#include "link_wire.h"

namespace boardlink {

namespace {

constexpr pb_size_t kMaxValues = static_cast<pb_size_t>(sizeof(cbla_ConfigSet{}.values) / sizeof(cbla_ParamValue));
static_assert(kMaxValues == cbla::kParamCount, "a ConfigSet can carry every parameter once");

// The service's own refusals (the engine's are cbla::describe's); each fits
// the reply's reason_text whole.
constexpr char kNoSuchNodeText[] = "no such node";
constexpr char kUnknownParamText[] = "unknown parameter";
constexpr char kStoreFailedText[] = "config store write failed";
static_assert(sizeof(kNoSuchNodeText) <= BoardLink::kReasonText &&
                  sizeof(kUnknownParamText) <= BoardLink::kReasonText &&
                  sizeof(kStoreFailedText) <= BoardLink::kReasonText,
              "the service's refusal texts fit a ConfigReply");

bool param_id_ok(uint32_t id) { return id >= 1U && id <= cbla::kParamCount; }

// Equal as far as the bus can see: every parameter in the table reads the same.
bool same_params(const cbla::EngineParams& a, const cbla::EngineParams& b) {
  for (const cbla::ParamRow& row : cbla::kParamRows) {
    float va = 0.0f, vb = 0.0f;
    const bool ha = cbla::param_get(a, row.id, &va), hb = cbla::param_get(b, row.id, &vb);
    if (ha != hb || (ha && va != vb)) return false;
  }
  return true;
}

void copy_text(char* dst, size_t cap, const char* src) {
  if (cap == 0U) return;
  size_t i = 0U;
  // ASCII only: a cut multi-byte character would break the UTF-8 check.
  for (; src != nullptr && src[i] != '\0' && i + 1U < cap; ++i) {
    const char c = src[i];
    dst[i] = (static_cast<unsigned char>(c) < 0x80U) ? c : '?';
  }
  dst[i] = '\0';
}

}  // namespace

void BoardLink::reply(uint8_t to, uint32_t node, uint8_t reason, uint8_t param, const char* text) {
  ++counters_.requests;
  cbla_ConfigReply r = cbla_ConfigReply_init_zero;
  r.node = static_cast<uint8_t>(node);
  r.accepted = reason == kOk;
  r.reason = reason;
  r.param = param;
  copy_text(r.reason_text, sizeof(r.reason_text), text);
  r.config_version = board_ != nullptr ? board_->config_version() : 0U;
  if (node_exists(node)) {
    for (const cbla::ParamRow& row : cbla::kParamRows) {
      float v = 0.0f;
      if (r.values_count < kMaxValues && board_->get_param(static_cast<uint8_t>(node), row.id, &v)) {
        r.values[r.values_count].id = static_cast<uint8_t>(row.id);
        r.values[r.values_count].value = v;
        ++r.values_count;
      }
    }
    r.telemetry_decimation = decimation_[node];
  }
  if (!bus::send(sender_, to, r)) ++counters_.replies_lost;
}

void BoardLink::config_get(uint8_t from, uint32_t node) {
  if (!node_exists(node)) {
    reply(from, node, kUnknownNode, 0U, kNoSuchNodeText);
    return;
  }
  reply(from, node, kOk, 0U, "");
}

// All or nothing: every value goes into a copy; only a copy that validates
// as a whole (and fits the engine's memory) replaces the node's params.
void BoardLink::config_set(uint8_t from, const cbla_ConfigSet& m) {
  if (!node_exists(m.node)) {
    ++counters_.config_rejected;
    reply(from, m.node, kUnknownNode, 0U, kNoSuchNodeText);
    return;
  }
  const pb_size_t n = m.values_count < kMaxValues ? m.values_count : kMaxValues;
  for (pb_size_t i = 0U; i < n; ++i) {
    if (!param_id_ok(m.values[i].id)) {
      ++counters_.config_rejected;
      reply(from, m.node, kUnknownParam, m.values[i].id, kUnknownParamText);
      return;
    }
  }
  const cbla::Engine* e = board_->engine(m.node);
  if (e == nullptr) {
    reply(from, m.node, kUnknownNode, 0U, kNoSuchNodeText);
    return;
  }
  const cbla::EngineParams before = e->params();
  cbla::EngineParams trial = before;
  // Write every value first and validate the result once: a set whose values
  // are only consistent together (epsilon_min above the old max...) is fine.
  for (pb_size_t i = 0U; i < n; ++i) {
    bool known = false;
    const cbla::ParamError err =
        cbla::param_write(trial, static_cast<cbla::ParamId>(m.values[i].id), m.values[i].value, &known);
    if (err != cbla::ParamError::kOk) {
      ++counters_.config_rejected;
      reply(from, m.node, kOutOfRange, m.values[i].id, cbla::describe(err));
      return;
    }
  }
  const cbla::ParamError fit = e->check(trial);  // every range, and the KGA ring capacity
  if (fit != cbla::ParamError::kOk) {
    ++counters_.config_rejected;
    reply(from, m.node, kOutOfRange, static_cast<uint8_t>(cbla::param_of(fit)), cbla::describe(fit));
    return;
  }
  if (same_params(trial, before)) {
    // Nothing changes (an empty set, or the current values again): accepted,
    // but neither the engine nor the store is touched (EEPROM wear).
    ++counters_.config_accepted;
    ++counters_.config_unchanged;
    reply(from, m.node, kOk, 0U, "");
    return;
  }
  const board::ConfigResult applied = board_->set_params(m.node, trial);
  if (applied.status == board::ConfigStatus::kNoSuchNode) {  // checked above; the board may have gone since
    ++counters_.config_rejected;
    reply(from, m.node, kUnknownNode, 0U, kNoSuchNodeText);
    return;
  }
  if (!applied.ok()) {
    ++counters_.config_rejected;
    reply(from, m.node, kOutOfRange, static_cast<uint8_t>(cbla::param_of(applied.param_error)),
          cbla::describe(applied.param_error));
    return;
  }
  if (!persist()) {
    // Not stored means not accepted: put the old values back, so what runs
    // is always what a restart would bring back.
    (void)board_->set_params(m.node, before);
    ++counters_.config_rejected;
    reply(from, m.node, kStorageError, 0U, kStoreFailedText);
    return;
  }
  ++counters_.config_accepted;
  reply(from, m.node, kOk, 0U, "");
}

void BoardLink::telemetry_rate(uint8_t from, const cbla_TelemetryRate& m) {
  const bool all = m.node == bus::kWholeBoard;
  if (!all && !node_exists(m.node)) {
    ++counters_.config_rejected;
    reply(from, m.node, kUnknownNode, 0U, kNoSuchNodeText);
    return;
  }
  uint16_t before[kNodes];
  bool changed = false;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    before[n] = decimation_[n];
    if (all || m.node == n) decimation_[n] = m.decimation;
    changed = changed || decimation_[n] != before[n];
  }
  if (!changed) {
    ++counters_.config_accepted;
    ++counters_.config_unchanged;
    reply(from, all ? 0U : m.node, kOk, 0U, "");
    return;
  }
  if (!persist()) {
    for (uint8_t n = 0U; n < kNodes; ++n) decimation_[n] = before[n];
    ++counters_.config_rejected;
    reply(from, all ? 0U : m.node, kStorageError, 0U, kStoreFailedText);
    return;
  }
  ++counters_.config_accepted;
  reply(from, all ? 0U : m.node, kOk, 0U, "");
}

bool BoardLink::persist() {
  if (store_ == nullptr) return true;  // nothing to keep it in: runtime-only config
  StoredLinkConfig c;
  for (uint8_t n = 0U; n < kNodes; ++n) {
    c.decimation[n] = decimation_[n];
    const cbla::Engine* e = board_ != nullptr ? board_->engine(n) : nullptr;
    c.present[n] = e != nullptr;
    if (e != nullptr) c.params[n] = e->params();
  }
  c.has_installation = installation_stored_;
  c.installation = installation_;
  uint8_t buf[kBlobSize];
  size_t len = 0U;
  if (!encode_blob(c, buf, sizeof(buf), &len) || !store_->save(buf, len)) {
    ++counters_.store_faults;
    return false;
  }
  return true;
}

}  // namespace boardlink
