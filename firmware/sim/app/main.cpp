// cbla-sim SCENARIO --out DIR [--force] [--seed N] [--policy cbla|random] [--virtual-inputs on|off] [--duration S]
//          [--realtime] [--socketcand HOST:PORT] [--steps-every N] [--no-bus-log] [--quiet]
// Exit codes: 0 ok, 1 runtime error, 2 bad arguments or scenario, 130 interrupted.
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "endpoint.h"
#include "run_folder.h"
#include "sim.h"

#ifndef CBLA_SOURCE_DIR
#define CBLA_SOURCE_DIR "."
#endif

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

constexpr const char* kUsage =
    "usage: cbla-sim SCENARIO --out DIR [--force] [--seed N] [--policy cbla|random] [--duration S]\n"
    "                [--virtual-inputs on|off] [--realtime] [--socketcand HOST:PORT] [--steps-every N] [--no-bus-log] "
    "[--quiet]\n";

int usage(const char* msg) {
  std::fprintf(stderr, "cbla-sim: %s\n%srun cbla-sim --help for the options\n", msg, kUsage);
  return 2;
}

void help() {
  std::printf(
      "%s"
      "\nRuns the board application of every board in SCENARIO against the physical\n"
      "models, in virtual time, as fast as the machine allows (deterministic for a seed).\n"
      "\n"
      "  SCENARIO             a JSON file, or a name in scenarios/ (exp1, exp1_band, exp2, row4)\n"
      "  --out DIR            run folder: steps.csv, summary.json, trees/, bus.log, config/;\n"
      "                       a new or empty folder (a previous run is never replaced silently)\n"
      "  --force              run in a folder that holds a previous run: its files are replaced,\n"
      "                       its config/ (the boards' stored configuration) is loaded and kept\n"
      "  --seed N             0..4294967295 (default: the scenario's)\n"
      "  --policy P           cbla (default) or random, the baseline\n"
      "  --virtual-inputs V   on or off: every board's virtual inputs (default: the scenario's\n"
      "                       \"virtual_inputs\", itself off by default; docs/engine.md)\n"
      "  --duration S         virtual seconds, 0.1..604800 (default: the scenario's)\n"
      "  --realtime           pace virtual time to the wall clock (to watch or attach live)\n"
      "  --socketcand H:P     serve the simulated bus to python-can's socketcand client\n"
      "  --steps-every N      steps.csv keeps every Nth step of each engine (default 1);\n"
      "                       summary.json still counts every step. For long runs.\n"
      "  --no-bus-log         do not write bus.log (about 140 MB per simulated day for exp2)\n"
      "  --quiet              no progress line\n"
      "\n"
      "Ctrl-C stops the run and still writes summary.json (\"interrupted\": true).\n"
      "Exit: 0 done, 1 runtime error, 2 bad arguments or scenario, 130 interrupted.\n",
      kUsage);
}

// A decimal number in [lo, hi]: digits, one point, an exponent; no hex, no
// inf/nan, no trailing garbage.
bool parse_number(const char* s, double lo, double hi, double* out) {
  if (s == nullptr || *s == '\0') return false;
  for (const char* c = s; *c != '\0'; ++c) {
    if (std::strchr("0123456789.eE+-", *c) == nullptr) return false;
  }
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end == s || *end != '\0' || !(v >= lo && v <= hi)) return false;
  *out = v;
  return true;
}
// A whole number in [lo, hi]; false for null, fractions, signs or junk.
bool parse_integer(const char* s, uint64_t lo, uint64_t hi, uint64_t* out) {
  if (s == nullptr || *s < '0' || *s > '9') return false;
  char* end = nullptr;
  errno = 0;
  const unsigned long long v = std::strtoull(s, &end, 10);
  if (errno != 0 || *end != '\0' || v < lo || v > hi) return false;
  *out = v;
  return true;
}
}  // namespace

int main(int argc, char** argv) {
  std::string scenario_arg;
  cbla::sim::RunOptions opt;
  bool force = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* name) -> const char* {
      if (i + 1 >= argc) return nullptr;
      (void)name;
      return argv[++i];
    };
    if (a == "--out") {
      const char* v = value("--out");
      if (!v) return usage("--out needs a directory");
      opt.out_dir = v;
    } else if (a == "--force") {
      force = true;
    } else if (a == "--seed") {
      if (!parse_integer(value("--seed"), 0, 4294967295U, &opt.seed))
        return usage("--seed needs an integer 0..4294967295");
      opt.seed_given = true;
    } else if (a == "--policy") {
      const char* v = value("--policy");
      if (v && std::strcmp(v, "cbla") == 0)
        opt.policy = cbla::Policy::kCbla;
      else if (v && std::strcmp(v, "random") == 0)
        opt.policy = cbla::Policy::kRandom;
      else
        return usage("--policy must be cbla or random");
    } else if (a == "--virtual-inputs") {
      const char* v = value("--virtual-inputs");
      if (v && std::strcmp(v, "on") == 0)
        opt.virtual_inputs = 1;
      else if (v && std::strcmp(v, "off") == 0)
        opt.virtual_inputs = 0;
      else
        return usage("--virtual-inputs must be on or off");
    } else if (a == "--duration") {
      const char* v = value("--duration");
      double d;
      if (!v || !parse_number(v, 0.1, 7 * 24 * 3600.0, &d)) return usage("--duration needs seconds in [0.1, 604800]");
      opt.duration_s = d;
    } else if (a == "--realtime") {
      opt.realtime = true;
    } else if (a == "--quiet") {
      opt.progress = false;
    } else if (a == "--socketcand") {
      const char* v = value("--socketcand");
      std::string host;
      uint16_t port = 0;
      if (!v || !cbla::sim::parse_host_port(v, &host, &port))
        return usage("--socketcand needs IPV4:PORT, a numeric address and a decimal port 0..65535");
      opt.socketcand = v;
    } else if (a == "--steps-every") {
      uint64_t n = 0;
      if (!parse_integer(value("--steps-every"), 1, 1000000, &n))
        return usage("--steps-every needs an integer 1..1000000");
      opt.steps_every = static_cast<uint32_t>(n);
    } else if (a == "--no-bus-log") {
      opt.bus_log = false;
    } else if (a == "-h" || a == "--help") {
      help();
      return 0;
    } else if (!a.empty() && a[0] == '-') {
      return usage(("unknown option " + a).c_str());
    } else if (scenario_arg.empty()) {
      scenario_arg = a;
    } else {
      return usage("more than one scenario given");
    }
  }
  if (scenario_arg.empty()) return usage("no scenario given");
  if (opt.out_dir.empty()) return usage("--out DIR is required");
  const std::string previous = cbla::sim::first_entry(opt.out_dir);
  if (!previous.empty() && !force) {
    std::fprintf(stderr,
                 "cbla-sim: --out %s is not empty (it holds %s): a previous run is never replaced silently;\n"
                 "  name a new folder, or add --force to replace its files (its config/ is loaded and kept)\n",
                 opt.out_dir.c_str(), previous.c_str());
    return 2;
  }
  const char* sdir = std::getenv("CBLA_SCENARIOS");
  std::string path;
  cbla::sim::Scenario sc;
  try {
    path = cbla::sim::resolve_scenario_path(scenario_arg, sdir ? sdir : CBLA_SOURCE_DIR "/scenarios");
    sc = cbla::sim::load_scenario(path);
  } catch (const std::exception& e) {  // ScenarioError, or anything else a malformed file provokes
    std::fprintf(stderr, "cbla-sim: %s\n", e.what());
    return 2;
  }
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  opt.stop = &g_stop;
  try {
    const cbla::sim::RunResult r = cbla::sim::run(sc, path, opt);
    std::fprintf(stderr, "cbla-sim: %s seed %llu: %.1f s simulated in %.2f s (%.0fx), %llu steps -> %s\n",
                 sc.name.c_str(), static_cast<unsigned long long>(opt.seed_given ? opt.seed : sc.seed), r.simulated_s,
                 r.wall_s, r.wall_s > 0 ? r.simulated_s / r.wall_s : 0.0, static_cast<unsigned long long>(r.steps),
                 opt.out_dir.c_str());
    return r.interrupted ? 130 : 0;
  } catch (const cbla::sim::ScenarioError& e) {
    std::fprintf(stderr, "cbla-sim: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cbla-sim: %s\n", e.what());
    return 1;
  }
}
