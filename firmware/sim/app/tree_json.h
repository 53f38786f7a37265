// trees/*.json: each engine's region tree (docs/simulator.md).
#pragma once
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cbla/engine.h"
#include "sim_board.h"

namespace cbla::sim {

// The regions of an engine's tree, with the names of its inputs.
nlohmann::json tree_json(const cbla::Engine& engine);

// OUT/trees/<board>_<node><suffix>.json for every engine of every board.
void write_trees(const std::string& out_dir, const std::vector<SimBoard>& boards, double now_s,
                 const std::string& suffix);

}  // namespace cbla::sim
