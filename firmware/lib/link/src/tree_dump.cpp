// BoardLink's tree dump: a TreeRequest plans the node's regions in
// pre-order, and the dump is paced into the TX queue region by region,
// leaving room for everything else (kTreeReserve), restarted if the tree
// splits meanwhile.
#include "link/board_link.h"

#include "link_wire.h"

namespace boardlink {

static_assert(sizeof(cbla_TreeRegion{}.coefficients) / sizeof(float) >= cbla::kMaxSensors * (cbla::kMaxInputs + 1U),
              "a leaf model fits one TreeRegion");

void BoardLink::tree_request(uint8_t from, uint32_t node) {
  if (!node_exists(node)) {
    reply(from, node, kUnknownNode, 0U, "no such node");
    return;
  }
  if (dump_.active) {
    reply(from, node, kBusy, 0U, "tree dump in progress");
    return;
  }
  const cbla::Engine* e = board_->engine(static_cast<uint8_t>(node));
  Dump d;
  if (e == nullptr || !plan_dump(*e, &d)) {
    reply(from, node, kBusy, 0U, "engine has no tree");
    return;
  }
  d.active = true;
  d.to = from;
  d.node = static_cast<uint8_t>(node);
  d.dump_id = next_dump_id_++;
  d.next = 0U;
  dump_ = d;
  ++counters_.requests;
  pump_dump();
}

bool BoardLink::plan_dump(const cbla::Engine& e, Dump* d) const {
  // Pre-order from the root with an explicit stack (no recursion): the
  // order is fixed now; region contents are read as each one is sent.
  uint8_t root = cbla::kNoRegion;
  for (uint8_t id = 0U; id < cbla::kMaxRegions; ++id) {
    cbla::RegionSnapshot s;
    if (e.snapshot(id, &s) && s.parent == cbla::kNoRegion) {
      root = id;
      break;
    }
  }
  if (root == cbla::kNoRegion) return false;
  d->count = 0U;
  uint8_t stack[cbla::kMaxRegions];
  uint8_t top = 0U;
  stack[top++] = root;
  while (top > 0U && d->count < cbla::kMaxRegions) {
    const uint8_t id = stack[--top];
    cbla::RegionSnapshot s;
    if (!e.snapshot(id, &s)) continue;
    d->order[d->count++] = id;
    if (!s.leaf) {
      // Right first so the left child comes out next.
      if (top < cbla::kMaxRegions && s.right < cbla::kMaxRegions) stack[top++] = s.right;
      if (top < cbla::kMaxRegions && s.left < cbla::kMaxRegions) stack[top++] = s.left;
    }
  }
  d->splits = e.split_count();
  return true;
}

// Queues the next regions of the dump while the TX queue keeps its reserve
// free, so a 31-region dump (up to ~1100 frames) never crowds out IrShares,
// telemetry or replies.
void BoardLink::pump_dump() {
  while (dump_.active) {
    if (dump_.next >= dump_.count || board_ == nullptr) {
      dump_.active = false;
      return;
    }
    if (tx_.size() + bus::kMaxTransferFrames > kTxCapacity - kTreeReserve) return;
    const cbla::Engine* e = board_->engine(dump_.node);
    // A dump spans several engine steps. Values may move on between two
    // regions, but if the tree split meanwhile its shape no longer matches
    // the planned order: start over under a new dump id (the host keeps
    // only complete dumps, keyed by id).
    if (e != nullptr && e->split_count() != dump_.splits) {
      Dump again;
      again.active = plan_dump(*e, &again);
      again.to = dump_.to;
      again.node = dump_.node;
      again.dump_id = next_dump_id_++;
      dump_ = again;
      ++counters_.tree_restarts;
      continue;
    }
    cbla::RegionSnapshot s;
    if (e == nullptr || !e->snapshot(dump_.order[dump_.next], &s)) {
      dump_.active = false;  // cannot happen (regions are never freed); end the dump
      ++counters_.replies_lost;
      return;
    }
    cbla_TreeRegion m = cbla_TreeRegion_init_zero;
    m.dump_id = dump_.dump_id;
    m.node = dump_.node;
    m.region_index = dump_.next;
    m.region_count = dump_.count;
    m.region_id = s.id;
    m.parent = s.parent;
    m.exemplar_count = s.exemplars;
    m.mean_error = s.mean_error;
    m.action_value = s.action_value;
    m.tau1 = s.tau1;
    m.is_leaf = s.leaf;
    if (s.leaf) {
      m.left = cbla::kNoRegion;
      m.right = cbla::kNoRegion;
      // Engine weights are features x outputs (row = feature); the wire
      // wants |S| x (|SM| + 1), row = output.
      const uint16_t nf = s.n_features, no = s.n_outputs;
      if (static_cast<uint32_t>(nf) * no <= sizeof(m.coefficients) / sizeof(float) && nf <= cbla::kMaxFeatures &&
          no <= cbla::kMaxSensors) {
        for (uint16_t o = 0U; o < no; ++o) {
          for (uint16_t f = 0U; f < nf; ++f) m.coefficients[o * nf + f] = s.weights[f * no + o];
        }
        m.coefficients_count = static_cast<pb_size_t>(nf * no);
      }
    } else {
      m.left = s.left;
      m.right = s.right;
      m.split_dim = s.split_dim;
      m.split_value = s.split_value;
    }
    if (!bus::send(sender_, dump_.to, m)) {
      ++counters_.replies_lost;
      dump_.active = false;  // an invalid region would fail again: end the dump
      return;
    }
    ++counters_.tree_regions;
    ++dump_.next;
  }
}

}  // namespace boardlink
