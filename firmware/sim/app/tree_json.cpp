#include "tree_json.h"

#include "node_stats.h"
#include "run_folder.h"

namespace cbla::sim {

using nlohmann::json;

json tree_json(const cbla::Engine& e) {
  json regions = json::array();
  for (uint8_t id = 0; id < cbla::kMaxRegions; ++id) {
    cbla::RegionSnapshot s;
    if (!e.snapshot(id, &s)) continue;
    json r = {{"id", s.id},
              {"leaf", s.leaf},
              {"exemplars", s.exemplars},
              {"mean_error", s.mean_error},
              {"action_value", s.action_value},
              {"tau1", s.tau1}};
    r["parent"] = s.parent == cbla::kNoRegion ? json(nullptr) : json(s.parent);
    if (!s.leaf) {
      r["left"] = s.left;
      r["right"] = s.right;
      r["split_dim"] = s.split_dim;
      r["split_value"] = s.split_value;
    }
    regions.push_back(r);
  }
  json names = json::array();
  const cbla::NodeSpec& sp = e.spec();
  for (uint8_t i = 0; i < sp.n_s; ++i) names.push_back(sp.s[i].name);
  for (uint8_t i = 0; i < sp.n_m; ++i) names.push_back(sp.m[i].name);
  return json{{"step", e.steps()}, {"inputs", names}, {"regions", regions}};
}

void write_trees(const std::string& out_dir, const std::vector<SimBoard>& boards, double now_s,
                 const std::string& suffix) {
  make_dir(out_dir + "/trees");
  for (const SimBoard& b : boards) {
    for (uint8_t n = 0; n < board::kNodesPerBoard; ++n) {
      const cbla::Engine* e = b.board->engine(n);
      if (e == nullptr) continue;
      json j = tree_json(*e);
      j["board"] = b.spec.id;
      j["node"] = kNodeNames[n];
      j["t"] = now_s;
      std::string path = out_dir;
      path += "/trees/";
      path += std::to_string(b.spec.id);
      path += "_";
      path += kNodeNames[n];
      path += suffix;
      path += ".json";
      write_file_atomically(path, j.dump(1) + "\n");
    }
  }
}

}  // namespace cbla::sim
