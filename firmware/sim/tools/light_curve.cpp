// light_curve: the Protocell's light path measured the way the board sees it.
// For each duty it settles the model (the CdS cell's lag), then takes one
// reading per 50 ms loop period and prints the sample mean and standard
// deviation beside the model's noise-free value: the source of the response
// figure and table in docs/physics.md.
//
//   light_curve [--linear] [--samples N] [--step PCT]   (CSV on stdout)
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "physics/protocell_model.h"

namespace {

int usage() {
  std::fprintf(stderr,
               "usage: light_curve [--linear] [--samples N] [--step PCT]\n"
               "  --linear     the abstract linear light path instead of the CdS divider\n"
               "  --samples N  readings per duty (default 20000, 1..1000000)\n"
               "  --step PCT   duty step in percent (default 5, 1..100)\n");
  return 2;
}

bool parse_long(const char* text, long lo, long hi, long* out) {
  char* end = nullptr;
  const long v = std::strtol(text, &end, 10);
  if (end == text || *end != '\0' || v < lo || v > hi) return false;
  *out = v;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  cbla::physics::ProtocellParams p;
  long samples = 20000;
  long step = 5;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--linear") == 0) {
      p.linear_response = true;
    } else if (std::strcmp(argv[i], "--samples") == 0 && i + 1 < argc) {
      if (!parse_long(argv[++i], 1, 1000000, &samples)) return usage();
    } else if (std::strcmp(argv[i], "--step") == 0 && i + 1 < argc) {
      if (!parse_long(argv[++i], 1, 100, &step)) return usage();
    } else {
      return usage();
    }
  }
  // The room's slow drift would blur the curve: hold the room still.
  p.drift_sigma_counts = 0.0f;
  p.room_drift_sigma_lux = 0.0f;
  cbla::physics::ProtocellModel m(p, 1U);
  std::printf("duty_pct,mean_counts,sd_counts,model_counts,model_sd_counts\n");
  float t = 0.0f;
  for (long d = 0; d <= 100; d += step) {
    m.set_duty(static_cast<float>(d));
    for (int k = 0; k < 40; ++k) m.update(t += 0.05f, 0.05f);  // 2 s: settled
    double sum = 0.0, sq = 0.0;
    for (long k = 0; k < samples; ++k) {
      m.update(t += 0.05f, 0.05f);
      const double v = m.read_counts();
      sum += v;
      sq += v * v;
    }
    const double mean = sum / static_cast<double>(samples);
    const double var = sq / static_cast<double>(samples) - mean * mean;
    std::printf("%ld,%.2f,%.3f,%.2f,%.3f\n", d, mean, std::sqrt(var > 0.0 ? var : 0.0),
                static_cast<double>(m.expected_counts()), static_cast<double>(m.noise_sigma()));
  }
  return 0;
}
