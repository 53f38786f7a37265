// BoardLink's installation service (commissioning): InstallationGet /
// InstallationSet and their InstallationReply, the confirmation step of an
// id change, and the helpers that carry an installation between the blob,
// the wire and a board::BoardConfig.
#include <cstring>

#include "link/board_link.h"
#include "link_wire.h"

namespace boardlink {

namespace {

constexpr uint8_t kConfirmNeeded = static_cast<uint8_t>(cbla_ReasonCode_REASON_CONFIRM_NEEDED);
constexpr uint8_t kIdInUse = static_cast<uint8_t>(cbla_ReasonCode_REASON_ID_IN_USE);

bool node_id_ok(uint32_t id) { return id >= bus::kMinNodeId && id <= bus::kMaxNodeId; }

// A token the host must echo: not a secret, only a number a repeated or
// stray request cannot carry by chance (never 0, which means "none").
uint32_t make_token(uint64_t now_us, uint8_t own_id, uint32_t salt) {
  uint64_t x = now_us ^ (static_cast<uint64_t>(own_id) << 40U) ^ (static_cast<uint64_t>(salt) << 20U);
  x ^= x >> 33U;
  x *= 0xFF51AFD7ED558CCDULL;
  x ^= x >> 33U;
  const uint32_t t = static_cast<uint32_t>(x & 0xFFFFFFFFU);
  return t == 0U ? 1U : t;
}

}  // namespace

const char* check_installation(const Installation& in) {
  if (!node_id_ok(in.board_id)) return "board id must be 1..127";
  if (in.tentacles > board::kTentacles) return "tentacles must be 0..3";
  if (!in.protocell && in.tentacles == 0U) return "a board needs at least one node";
  if (in.neighbour_count > board::kMaxNeighbours) return "at most 8 neighbours";
  for (uint8_t i = 0U; i < in.neighbour_count && i < board::kMaxNeighbours; ++i) {
    if (!node_id_ok(in.neighbours[i])) return "neighbour ids must be 1..127";
    if (in.neighbours[i] == in.board_id) return "a board is not its own neighbour";
    for (uint8_t j = 0U; j < i; ++j) {
      if (in.neighbours[j] == in.neighbours[i]) return "a neighbour is listed twice";
    }
  }
  bool terminated = false;
  for (size_t i = 0U; i < kNameCapacity; ++i) {
    const char c = in.name[i];
    if (c == '\0') {
      terminated = true;
      break;
    }
    if (c < ' ' || c > '~') return "name must be printable ASCII";
  }
  if (!terminated) return "name is longer than 16 bytes";
  return nullptr;
}

bool same_identity(const Installation& a, const Installation& b) {
  if (a.board_id != b.board_id || a.protocell != b.protocell || a.tentacles != b.tentacles || a.seed != b.seed ||
      a.neighbour_count != b.neighbour_count || a.neighbour_count > board::kMaxNeighbours) {
    return false;
  }
  for (uint8_t i = 0U; i < a.neighbour_count; ++i) {
    if (a.neighbours[i] != b.neighbours[i]) return false;
  }
  return true;
}

Installation installation_of(const board::BoardConfig& cfg) {
  Installation in;
  in.board_id = cfg.board_id;
  in.protocell = cfg.protocell;
  in.tentacles = cfg.tentacles;
  in.seed = static_cast<uint32_t>(cfg.seed & 0xFFFFFFFFU);
  in.neighbour_count = cfg.neighbour_count <= board::kMaxNeighbours ? cfg.neighbour_count : board::kMaxNeighbours;
  for (uint8_t i = 0U; i < in.neighbour_count; ++i) in.neighbours[i] = cfg.neighbours[i];
  return in;
}

void apply_installation(const Installation& in, board::BoardConfig* cfg) {
  if (cfg == nullptr) return;
  cfg->board_id = in.board_id;
  cfg->protocell = in.protocell;
  cfg->tentacles = in.tentacles;
  cfg->seed = in.seed;
  cfg->neighbour_count = in.neighbour_count <= board::kMaxNeighbours ? in.neighbour_count : board::kMaxNeighbours;
  for (uint8_t i = 0U; i < board::kMaxNeighbours; ++i) {
    cfg->neighbours[i] = i < cfg->neighbour_count ? in.neighbours[i] : 0U;
  }
}

bool load_installation(ConfigStore* store, Installation* out) {
  if (store == nullptr || out == nullptr) return false;
  uint8_t buf[kBlobSize];
  size_t len = 0U;
  if (!store->load(buf, sizeof(buf), &len) || len == 0U) return false;
  StoredLinkConfig c;
  if (decode_blob(buf, len, &c) != BlobError::kOk || !c.has_installation) return false;
  *out = c.installation;
  return true;
}

// ------------------------------------------------------------------ heard ids

void BoardLink::note_heard(uint8_t id, uint64_t now_us) {
  if (now_us - heard_window_start_us_ >= kIdHeardWindowUs) {
    // A new window: the current one becomes the previous one.
    std::memcpy(heard_[1], heard_[0], sizeof(heard_[0]));
    std::memset(heard_[0], 0, sizeof(heard_[0]));
    heard_window_start_us_ = now_us;
  }
  if (id < 128U) heard_[0][id / 32U] |= uint32_t{1} << (id % 32U);
}

bool BoardLink::id_heard(uint8_t id) const {
  if (id >= 128U) return false;
  const uint32_t bit = uint32_t{1} << (id % 32U);
  return ((heard_[0][id / 32U] | heard_[1][id / 32U]) & bit) != 0U;
}

// ------------------------------------------------------------------ service

void BoardLink::installation_reply(uint8_t to, uint8_t reason, const char* text, uint32_t token) {
  ++counters_.requests;
  cbla_InstallationReply r = cbla_InstallationReply_init_zero;
  r.accepted = reason == kOk;
  r.reason = reason;
  size_t i = 0U;
  for (; text != nullptr && text[i] != '\0' && i + 1U < sizeof(r.reason_text); ++i) r.reason_text[i] = text[i];
  r.reason_text[i] = '\0';
  const Installation& in = installation_;
  r.board_id = in.board_id;
  r.protocell = in.protocell;
  r.tentacles = in.tentacles;
  r.neighbours_count = in.neighbour_count <= board::kMaxNeighbours ? in.neighbour_count : board::kMaxNeighbours;
  for (pb_size_t k = 0U; k < r.neighbours_count; ++k) r.neighbours[k] = in.neighbours[k];
  r.seed = in.seed;
  static_assert(sizeof(r.name) == sizeof(in.name), "one name size");
  std::memcpy(r.name, in.name, sizeof(r.name));
  r.name[sizeof(r.name) - 1U] = '\0';
  r.restart_needed = !same_identity(installation_, running_);
  r.confirm_token = token;
  if (!bus::send(sender_, to, r)) ++counters_.replies_lost;
}

// All or nothing; an id change needs the token of a first, refused try.
void BoardLink::installation_set(uint8_t from, bool broadcast, const cbla_InstallationSet& m, uint64_t now_us) {
  Installation trial;
  trial.board_id = m.board_id;
  trial.protocell = m.protocell;
  trial.tentacles = m.tentacles;
  trial.seed = m.seed;
  trial.neighbour_count = static_cast<uint8_t>(m.neighbours_count);
  for (pb_size_t i = 0U; i < m.neighbours_count && i < board::kMaxNeighbours; ++i)
    trial.neighbours[i] = m.neighbours[i];
  static_assert(sizeof(trial.name) == sizeof(m.name), "one name size");
  std::memcpy(trial.name, m.name, sizeof(trial.name));
  if (const char* why = check_installation(trial)) {
    ++counters_.config_rejected;
    installation_reply(from, kOutOfRange, why, 0U);
    return;
  }
  if (board_ != nullptr) {
    // The board's own rules over the rest of its configuration, as the next start will apply them.
    board::BoardConfig next = board_->config();
    apply_installation(trial, &next);
    if (const char* why = next.validate()) {
      ++counters_.config_rejected;
      installation_reply(from, kOutOfRange, why, 0U);
      return;
    }
  }
  if (trial.board_id != installation_.board_id) {
    // A board id is what every other board and the host know this one by:
    // never from a request for every board, never one already on the bus,
    // and only when asked twice.
    const char* refused = nullptr;
    uint8_t reason = kOutOfRange;
    if (broadcast) {
      refused = "an id change must be sent to one board";
    } else if (trial.board_id == from || id_heard(trial.board_id)) {
      refused = "that id is in use on the bus";
      reason = kIdInUse;
    }
    if (refused != nullptr) {
      ++counters_.config_rejected;
      ++counters_.id_changes_refused;
      installation_reply(from, reason, refused, 0U);
      return;
    }
    const bool confirmed =
        m.confirm != 0U && m.confirm == confirm_token_ && confirm_id_ == trial.board_id && now_us < confirm_until_us_;
    if (!confirmed) {
      confirm_token_ = make_token(now_us, cfg_.node_id, counters_.requests);
      confirm_id_ = trial.board_id;
      confirm_until_us_ = now_us + kConfirmWindowUs;
      ++counters_.id_changes_refused;
      installation_reply(from, kConfirmNeeded, "send again with confirm_token to change the id", confirm_token_);
      return;
    }
  }
  confirm_token_ = 0U;  // a token serves once
  const bool same_name = std::strncmp(trial.name, installation_.name, kNameCapacity) == 0;
  if (installation_stored_ && same_identity(trial, installation_) && same_name) {
    ++counters_.config_accepted;
    ++counters_.config_unchanged;  // nothing written (wear)
    installation_reply(from, kOk, "", 0U);
    return;
  }
  const Installation before = installation_;
  const bool was_stored = installation_stored_;
  installation_ = trial;
  installation_stored_ = true;
  if (!persist()) {
    installation_ = before;
    installation_stored_ = was_stored;
    ++counters_.config_rejected;
    installation_reply(from, kStorageError, "config store write failed", 0U);
    return;
  }
  ++counters_.config_accepted;
  installation_reply(from, kOk, "", 0U);
}

}  // namespace boardlink
