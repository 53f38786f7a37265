#include "physics/occupants.h"

namespace cbla::physics {

const char* OccupantPath::validate() const {
  if (!finite(enter_s)) return "occupant enter_s must be finite";
  if (std::isnan(leave_s) || !(leave_s > enter_s)) return "occupant leave_s must be after enter_s";
  if (!finite(radius_m) || radius_m < 0.0f || radius_m > 2.0f) return "occupant radius_m must be in [0, 2] m";
  if (waypoints.empty()) return "occupant path needs at least one waypoint";
  for (std::size_t i = 0; i < waypoints.size(); ++i) {
    const Waypoint& w = waypoints[i];
    if (!finite(w.t_s) || !finite(w.x_m) || !finite(w.y_m)) return "occupant waypoint must be finite";
    if (i > 0 && !(w.t_s > waypoints[i - 1].t_s)) return "occupant waypoint times must strictly increase";
  }
  return nullptr;
}

Vec2 OccupantPath::position(float t_s) const {
  if (waypoints.empty()) return Vec2{};
  if (t_s <= waypoints.front().t_s) return Vec2{waypoints.front().x_m, waypoints.front().y_m};
  for (std::size_t i = 1; i < waypoints.size(); ++i) {
    const Waypoint& b = waypoints[i];
    if (t_s < b.t_s) {
      const Waypoint& a = waypoints[i - 1];
      const float u = (t_s - a.t_s) / (b.t_s - a.t_s);
      return Vec2{a.x_m + u * (b.x_m - a.x_m), a.y_m + u * (b.y_m - a.y_m)};
    }
  }
  return Vec2{waypoints.back().x_m, waypoints.back().y_m};
}

const char* ViewCone::validate() const {
  if (!finite(x_m) || !finite(y_m) || !finite(facing_deg)) return "view cone pose must be finite";
  if (!finite(half_angle_deg) || half_angle_deg <= 0.0f || half_angle_deg > 180.0f)
    return "view cone half_angle_deg must be in (0, 180]";
  if (!finite(range_m) || range_m <= 0.0f) return "view cone range_m must be > 0";
  return nullptr;
}

OccupantPath walk_past(float t_start_s, Vec2 from, Vec2 to, float speed_mps, float radius_m) {
  OccupantPath p;
  p.radius_m = radius_m;
  p.enter_s = t_start_s;
  const float dx = to.x_m - from.x_m;
  const float dy = to.y_m - from.y_m;
  const float length = std::sqrt(dx * dx + dy * dy);
  // A non-positive speed gives an invalid path (leave_s not after enter_s),
  // which Occupants::add rejects.
  const float duration = speed_mps > 0.0f ? length / speed_mps : 0.0f;
  p.leave_s = t_start_s + duration;
  p.waypoints.push_back(Waypoint{t_start_s, from.x_m, from.y_m});
  if (duration > 0.0f) p.waypoints.push_back(Waypoint{p.leave_s, to.x_m, to.y_m});
  return p;
}

const char* Occupants::add(const OccupantPath& path) {
  const char* err = path.validate();
  if (err == nullptr) paths_.push_back(path);
  return err;
}

std::vector<Vec2> Occupants::positions(float t_s) const {
  std::vector<Vec2> out;
  for (const OccupantPath& p : paths_) {
    if (p.present(t_s)) out.push_back(p.position(t_s));
  }
  return out;
}

float Occupants::nearest_distance(float x_m, float y_m, float t_s) const {
  float best = kNoOccupant;
  for (const OccupantPath& p : paths_) {
    if (!p.present(t_s)) continue;
    const Vec2 q = p.position(t_s);
    const float dx = q.x_m - x_m;
    const float dy = q.y_m - y_m;
    const float d = std::sqrt(dx * dx + dy * dy) - p.radius_m;
    best = std::fmin(best, std::fmax(d, 0.0f));
  }
  return best;
}

float Occupants::nearest_in_view(const ViewCone& cone, float t_s) const {
  const float fx = std::cos(deg_to_rad(cone.facing_deg));
  const float fy = std::sin(deg_to_rad(cone.facing_deg));
  const float half = deg_to_rad(cone.half_angle_deg);
  float best = kNoOccupant;
  for (const OccupantPath& p : paths_) {
    if (!p.present(t_s)) continue;
    const Vec2 q = p.position(t_s);
    const float vx = q.x_m - cone.x_m;
    const float vy = q.y_m - cone.y_m;
    const float centre = std::sqrt(vx * vx + vy * vy);
    const float surface = std::fmax(centre - p.radius_m, 0.0f);
    if (surface > cone.range_m) continue;
    if (centre > p.radius_m) {
      // Angle between the facing direction and the body centre, minus the
      // body's angular half-width: the disc overlaps the sector if <= half.
      const float off_axis = std::fabs(std::atan2(fx * vy - fy * vx, fx * vx + fy * vy));
      const float body_half = std::asin(clampf(p.radius_m / centre, 0.0f, 1.0f));
      if (off_axis - body_half > half) continue;
    }
    best = std::fmin(best, surface);
  }
  return best;
}

}  // namespace cbla::physics
