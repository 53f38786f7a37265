// Receive-side conformance vectors (proto/vectors/rx/*.rxvec) against
// bus::Reassembler; host/tests/test_bus_rx_vectors.py runs the same files
// against the host's Reassembler. Format: proto/README.md, "Test vectors".
// Each file is one test case, RxVectors.<file name>, registered when the
// program starts, so both ctest and `pio test` list one case per vector.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <system_error>
#include <vector>

#include "bus/transfer.h"
#include "vector_text.h"

namespace {

using vector_text::parse_hex;
using vector_text::parse_number;

// The counters a vector states. decode_errors and range_errors are counted by
// decode_transfer(), above the reassembler, and stay out of the vectors.
struct CounterField {
  const char* name;
  uint32_t bus::RxCounters::*member;
};
constexpr CounterField kCounters[] = {
    {"frames", &bus::RxCounters::frames},
    {"transfers", &bus::RxCounters::transfers},
    {"ignored", &bus::RxCounters::ignored},
    {"discarded", &bus::RxCounters::discarded},
    {"malformed", &bus::RxCounters::malformed},
    {"missing_start", &bus::RxCounters::missing_start},
    {"toggle_errors", &bus::RxCounters::toggle_errors},
    {"duplicates", &bus::RxCounters::duplicates},
    {"crc_errors", &bus::RxCounters::crc_errors},
    {"oversize", &bus::RxCounters::oversize},
    {"timeouts", &bus::RxCounters::timeouts},
    {"no_free_slot", &bus::RxCounters::no_free_slot},
    {"interrupted", &bus::RxCounters::interrupted},
};
constexpr size_t kCounterCount = sizeof(kCounters) / sizeof(kCounters[0]);
constexpr size_t kDecodeCounters = 2U;  // decode_errors, range_errors
static_assert(sizeof(bus::RxCounters) == (kCounterCount + kDecodeCounters) * sizeof(uint32_t),
              "a counter was added to RxCounters: add it here, to the vectors and to proto/README.md");

// Message names of proto/cbla.proto, as the vectors name the kinds.
struct KindName {
  const char* name;
  bus::Kind kind;
};
constexpr KindName kKindNames[] = {
    {"IrShare", bus::Kind::kIrShare},
    {"FaultReport", bus::Kind::kFaultReport},
    {"ConfigSet", bus::Kind::kConfigSet},
    {"ConfigGet", bus::Kind::kConfigGet},
    {"TelemetryRate", bus::Kind::kTelemetryRate},
    {"ConfigReply", bus::Kind::kConfigReply},
    {"Heartbeat", bus::Kind::kHeartbeat},
    {"TreeRequest", bus::Kind::kTreeRequest},
    {"StepTelemetry", bus::Kind::kStepTelemetry},
    {"TreeRegion", bus::Kind::kTreeRegion},
    {"InstallationGet", bus::Kind::kInstallationGet},
    {"InstallationSet", bus::Kind::kInstallationSet},
    {"InstallationReply", bus::Kind::kInstallationReply},
    {"ActivityShare", bus::Kind::kActivityShare},
};
static_assert(sizeof(kKindNames) / sizeof(kKindNames[0]) == bus::kKindCount, "one name per kind");

const char* kind_name(bus::Kind k) {
  for (const auto& n : kKindNames) {
    if (n.kind == k) return n.name;
  }
  return "?";
}

constexpr uint64_t kU32Max = 0xFFFFFFFFULL;
constexpr uint8_t kMaxSlots = 16U;           // the slot array run() gives the reassembler
constexpr size_t kMaxStatedFrameData = 64U;  // lengths no classic controller produces can still be stated

struct Expected {
  bus::Kind kind = bus::Kind::kIrShare;
  uint64_t source = 0, destination = 0, transfer_id = 0, timestamp_ms = 0;
  std::vector<uint8_t> payload;
};

struct Step {
  enum class Op { kFrame, kExpire, kCheckCounters };
  Op op = Op::kFrame;
  int line = 0;
  uint64_t t_ms = 0;
  bus::CanFrame frame;
  bool delivers = false;
  Expected transfer;
  uint64_t counters[kCounterCount] = {};
};

struct RxVector {
  std::string file;
  uint64_t slots = 4, timeout_ms = bus::kDefaultTransferTimeoutMs, local = 0;
  bool promiscuous = false;
  std::vector<Step> steps;
};

std::string join_counter_names() {
  std::string s;
  for (const auto& c : kCounters) {
    s += std::string(s.empty() ? "" : " ") + c.name;
  }
  return s;
}

// One statement; false with *error set when it breaks the format.
bool parse_statement(const std::vector<std::string>& w, int line, RxVector* v, std::vector<std::string>* seen,
                     std::string* error) {
  const std::string& word = w[0];
  const size_t n = w.size() - 1;
  auto want = [&](size_t count) {
    if (n != count) *error = word + " takes " + std::to_string(count) + " values, got " + std::to_string(n);
    return n == count;
  };
  auto number = [&](const std::string& text, uint64_t lo, uint64_t hi, const char* what, uint64_t* out) {
    if (!parse_number(text, lo, hi, out)) {
      *error =
          std::string(what) + ": '" + text + "' is not a number in " + std::to_string(lo) + ".." + std::to_string(hi);
      return false;
    }
    return true;
  };
  if (word == "slots" || word == "timeout_ms" || word == "local" || word == "promiscuous") {
    if (!v->steps.empty()) {
      *error = word + " must come before the first frame";
      return false;
    }
    if (std::find(seen->begin(), seen->end(), word) != seen->end()) {
      *error = word + " twice";
      return false;
    }
    seen->push_back(word);
    if (word == "promiscuous") {
      v->promiscuous = true;
      return want(0);
    }
    if (!want(1)) return false;
    if (word == "slots") return number(w[1], 1, kMaxSlots, "slots", &v->slots);
    if (word == "timeout_ms") return number(w[1], 1, kU32Max, "timeout_ms", &v->timeout_ms);
    return number(w[1], 0, bus::kMaxNodeId, "local", &v->local);
  }
  Step s;
  s.line = line;
  if (word == "frame") {
    std::vector<uint8_t> data;
    if (!want(3) || !number(w[1], 0, kU32Max, "t_ms", &s.t_ms)) return false;
    if (!vector_text::parse_hex_u32(w[2], &s.frame.id)) {
      *error = "frame id '" + w[2] + "' is not hex of at most 8 digits";
      return false;
    }
    if (!parse_hex(w[3], kMaxStatedFrameData, &data)) {
      *error = "frame data '" + w[3] + "' is not hex of at most 64 bytes";
      return false;
    }
    s.frame.len = static_cast<uint8_t>(data.size());  // may exceed 8: the reassembler must refuse it
    std::copy_n(data.begin(), std::min<size_t>(data.size(), bus::kMaxFrameData), s.frame.data);
  } else if (word == "transfer") {
    if (v->steps.empty() || v->steps.back().op != Step::Op::kFrame || v->steps.back().delivers) {
      *error = "transfer must follow the frame that completes it";
      return false;
    }
    if (!want(6)) return false;
    Expected& e = v->steps.back().transfer;
    const auto kind =
        std::find_if(std::begin(kKindNames), std::end(kKindNames), [&](const KindName& k) { return w[1] == k.name; });
    if (kind == std::end(kKindNames)) {
      *error = "unknown kind '" + w[1] + "'";
      return false;
    }
    e.kind = kind->kind;
    if (!number(w[2], 1, bus::kMaxNodeId, "source", &e.source) ||
        !number(w[3], 0, bus::kMaxNodeId, "destination", &e.destination) ||
        !number(w[4], 0, bus::kTransferIdMask, "transfer id", &e.transfer_id) ||
        !number(w[5], 0, kU32Max, "t_ms", &e.timestamp_ms)) {
      return false;
    }
    if (!parse_hex(w[6], bus::kMaxTransferPayload, &e.payload)) {
      *error = "payload '" + w[6] + "' is not hex of at most 384 bytes";
      return false;
    }
    v->steps.back().delivers = true;
    return true;
  } else if (word == "expire") {
    s.op = Step::Op::kExpire;
    if (!want(1) || !number(w[1], 0, kU32Max, "t_ms", &s.t_ms)) return false;
  } else if (word == "counters") {
    s.op = Step::Op::kCheckCounters;
    bool stated[kCounterCount] = {};
    for (size_t i = 1; i < w.size(); ++i) {
      const size_t eq = w[i].find('=');
      const std::string name = w[i].substr(0, eq);
      const auto* c = std::find_if(std::begin(kCounters), std::end(kCounters),
                                   [&](const CounterField& f) { return name == f.name; });
      if (eq == std::string::npos || c == std::end(kCounters)) {
        *error = "counters: '" + w[i] + "' is not <counter>=<n> (counters: " + join_counter_names() + ")";
        return false;
      }
      const size_t k = static_cast<size_t>(c - std::begin(kCounters));
      if (stated[k]) {
        *error = "counters: " + name + " twice";
        return false;
      }
      stated[k] = true;
      if (!number(w[i].substr(eq + 1), 0, kU32Max, c->name, &s.counters[k])) return false;
    }
    std::string missing;
    for (size_t k = 0; k < kCounterCount; ++k) {
      if (!stated[k]) missing += std::string(" ") + kCounters[k].name;
    }
    if (!missing.empty()) {
      *error = "counters: every counter must be stated, missing" + missing;
      return false;
    }
  } else {
    *error = "unknown statement '" + word + "'";
    return false;
  }
  v->steps.push_back(s);
  return true;
}

// Reads one vector; false with *error = "file:line: what" when it breaks the format.
bool parse_rx(const std::string& file, std::istream& in, RxVector* v, std::string* error) {
  v->file = file;
  std::vector<std::string> seen;
  std::string raw;
  for (int line = 1; std::getline(in, raw); ++line) {
    std::istringstream ls(vector_text::strip_comment(raw));
    std::vector<std::string> words;
    for (std::string w; ls >> w;) {
      words.push_back(w);
    }
    if (!words.empty() && !parse_statement(words, line, v, &seen, error)) {
      *error = file + ":" + std::to_string(line) + ": " + *error;
      return false;
    }
  }
  if (std::none_of(v->steps.begin(), v->steps.end(), [](const Step& s) { return s.op == Step::Op::kFrame; })) {
    *error = file + ": no frame";
    return false;
  }
  if (v->steps.back().op != Step::Op::kCheckCounters) {
    *error = file + ": must end with a counters line (the final value of every counter)";
    return false;
  }
  return true;
}

std::string describe(bus::Kind kind, uint64_t src, uint64_t dst, uint64_t tid, uint64_t t, const uint8_t* p, size_t n) {
  std::ostringstream o;
  o << kind_name(kind) << " " << src << " " << dst << " " << tid << " " << t << " ";
  static const char* d = "0123456789abcdef";
  for (size_t i = 0; i < n; ++i) {
    o << d[p[i] >> 4] << d[p[i] & 15];
  }
  if (n == 0) o << "-";
  return o.str();
}

// Every difference between what the vector states and what bus::Reassembler
// does, as "file:line: ..." messages (empty when it conforms).
std::vector<std::string> run(const RxVector& v) {
  std::vector<std::string> problems;
  bus::RxSlot slots[kMaxSlots];
  bus::RxConfig cfg;
  cfg.local_node_id = static_cast<uint8_t>(v.local);
  cfg.promiscuous = v.promiscuous;
  cfg.timeout_ms = static_cast<uint32_t>(v.timeout_ms);
  bus::Reassembler rx;
  if (!rx.init(slots, static_cast<uint8_t>(v.slots), cfg)) {
    return {v.file + ": the reassembler refused the configuration"};
  }
  for (const Step& s : v.steps) {
    const std::string where = v.file + ":" + std::to_string(s.line) + ": ";
    switch (s.op) {
      case Step::Op::kFrame: {
        bus::RxTransfer t;
        const bool done = rx.push(s.frame, static_cast<uint32_t>(s.t_ms), &t);
        const std::string got =
            done ? describe(t.id.kind, t.id.source, t.id.destination, t.transfer_id, t.timestamp_ms, t.payload, t.size)
                 : "nothing";
        const Expected& e = s.transfer;
        const std::string want = s.delivers ? describe(e.kind, e.source, e.destination, e.transfer_id, e.timestamp_ms,
                                                       e.payload.data(), e.payload.size())
                                            : "nothing";
        if (got != want) problems.push_back(where + "delivered " + got + ", expected " + want);
        break;
      }
      case Step::Op::kExpire: rx.expire(static_cast<uint32_t>(s.t_ms)); break;
      case Step::Op::kCheckCounters:
        for (size_t k = 0; k < kCounterCount; ++k) {
          const uint32_t got = rx.counters().*kCounters[k].member;
          if (got != s.counters[k]) {
            problems.push_back(where + kCounters[k].name + " is " + std::to_string(got) + ", expected " +
                               std::to_string(s.counters[k]));
          }
        }
        break;
    }
  }
  if (rx.counters().decode_errors != 0U || rx.counters().range_errors != 0U) {
    problems.push_back(v.file + ": the reassembler moved a decode counter");
  }
  return problems;
}

std::vector<std::filesystem::path> vector_paths() {
  std::vector<std::filesystem::path> out;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(std::filesystem::path(CBLA_SOURCE_DIR) / "proto/vectors/rx", ec), end;
       !ec && it != end; it.increment(ec)) {
    if (it->path().extension() == ".rxvec") out.push_back(it->path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

class RxVectorTest : public ::testing::Test {
 public:
  explicit RxVectorTest(std::filesystem::path path) : path_(std::move(path)) {}
  void TestBody() override {
    std::ifstream in(path_);
    ASSERT_TRUE(in.good()) << path_;
    RxVector v;
    std::string error;
    ASSERT_TRUE(parse_rx(path_.filename().string(), in, &v, &error)) << error;  // a failure, not a skip
    for (const auto& p : run(v)) {
      ADD_FAILURE() << p;
    }
  }

 private:
  std::filesystem::path path_;
};

// One case per file, before main() runs the tests.
const size_t kRegistered = [] {
  const auto paths = vector_paths();
  for (const auto& p : paths) {
    ::testing::RegisterTest("RxVectors", p.stem().string().c_str(), nullptr, nullptr, __FILE__, __LINE__,
                            [p]() -> ::testing::Test* { return new RxVectorTest(p); });
  }
  return paths.size();
}();

TEST(RxVectorFormat, TheVectorsAreThere) {
  // A missing or renamed directory must fail, not leave zero cases.
  EXPECT_GE(kRegistered, 15U);
}

bool parse_text(const std::string& text, RxVector* v, std::string* error) {
  std::istringstream in(text);
  return parse_rx("x.rxvec", in, v, error);
}

std::string all_zero() {
  std::string s = "counters";
  for (const auto& c : kCounters) s += std::string(" ") + c.name + "=0";
  return s;
}

TEST(RxVectorFormat, ABadVectorFileIsAnError) {
  const std::string zero = all_zero();
  const std::string frame = "frame 1 140 00e0\n";
  const std::pair<std::string, std::string> cases[] = {
      {frame, "must end with a counters line"},
      {frame + "counters frames=1\n", "missing transfers"},
      {frame + zero + " frames=1\n", "frames twice"},
      {frame + "counters frame=1\n", "'frame=1'"},
      {"frame -1 140 00e0\n" + zero + "\n", "not a number"},
      {"frame 0x100000000 140 00e0\n" + zero + "\n", "not a number"},
      {"frame 1 140 0e0\n" + zero + "\n", "not hex"},
      {"frame 1 0x140 00e0\n" + zero + "\n", "frame id"},
      {"frame 1 140\n" + zero + "\n", "takes 3 values"},
      {"transfer IrShare 1 0 0 1 00\n" + zero + "\n", "must follow the frame"},
      {frame + "transfer Nothing 1 0 0 1 00\n" + zero + "\n", "unknown kind"},
      {frame + "transfer IrShare 1 0 0 1 00\ntransfer IrShare 1 0 0 1 00\n" + zero + "\n", "must follow the frame"},
      {frame + "slots 2\n" + zero + "\n", "before the first frame"},
      {"slots 17\n" + frame + zero + "\n", "1..16"},
      {"slots 0\n" + frame + zero + "\n", "1..16"},
      {"local 128\n" + frame + zero + "\n", "0..127"},
      {"expire 5\n" + zero + "\n", "no frame"},
      {"frobnicate 1\n", "unknown statement"},
  };
  for (const auto& c : cases) {
    RxVector v;
    std::string error;
    EXPECT_FALSE(parse_text(c.first, &v, &error)) << c.first;
    EXPECT_NE(error.find(c.second), std::string::npos) << error;
    EXPECT_EQ(error.rfind("x.rxvec:", 0), 0U) << error;
  }
}

TEST(RxVectorFormat, TheRunnerReportsAWrongExpectation) {
  // IrShare 0x0140 (source 5) payload 00: delivered at once, counted once.
  std::string counted = all_zero();
  counted.replace(counted.find("frames=0"), 8, "frames=1");
  counted.replace(counted.find("transfers=0"), 11, "transfers=1");
  const std::string good = "frame 7 140 00e0\ntransfer IrShare 5 0 0 7 00\n" + counted + "\n";
  auto problems = [](std::string text) {
    RxVector v;
    std::string error;
    EXPECT_TRUE(parse_text(text, &v, &error)) << error;
    return run(v);
  };
  EXPECT_TRUE(problems(good).empty());
  std::string wrong_tid = good;
  wrong_tid.replace(wrong_tid.find("IrShare 5 0 0 7"), 15, "IrShare 5 0 0 8");
  ASSERT_EQ(problems(wrong_tid).size(), 1U);
  EXPECT_NE(problems(wrong_tid)[0].find("delivered"), std::string::npos);
  std::string wrong_count = good;
  wrong_count.replace(wrong_count.find("frames=1"), 8, "frames=2");
  ASSERT_EQ(problems(wrong_count).size(), 1U);
  EXPECT_NE(problems(wrong_count)[0].find("frames is 1, expected 2"), std::string::npos);
  std::string silent = good;
  silent.erase(silent.find("transfer "), std::string("transfer IrShare 5 0 0 7 00\n").size());
  ASSERT_EQ(problems(silent).size(), 1U);
  EXPECT_NE(problems(silent)[0].find("expected nothing"), std::string::npos);
}

}  // namespace
