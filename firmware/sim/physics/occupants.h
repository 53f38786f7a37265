// Scripted room occupants: people who walk into the sculpture space.
//
// Room coordinates are metres on the floor plane (x, y). An occupant is a
// disc of radius radius_m (a person seen from above) following a path of
// timed waypoints with linear interpolation. Present in [enter_s, leave_s).
// Occupants do not occlude each other (a simplification: the scenarios have
// one or two people at a time).
#pragma once
#include <cstddef>
#include <vector>

#include "physics/common.h"

namespace cbla::physics {

struct Vec2 {
  float x_m = 0.0f;
  float y_m = 0.0f;
};

struct Waypoint {
  float t_s = 0.0f;  // virtual time at which the occupant is at (x_m, y_m)
  float x_m = 0.0f;
  float y_m = 0.0f;
};

struct OccupantPath {
  float enter_s = 0.0f;         // s, occupant appears
  float leave_s = kNoOccupant;  // s, occupant disappears (infinity: stays)
  float radius_m = 0.2f;        // m, body half-width: an adult's shoulders
  // Strictly increasing t_s. Before the first waypoint the occupant stands at
  // it, after the last one at the last.
  std::vector<Waypoint> waypoints;

  const char* validate() const;
  bool present(float t_s) const { return t_s >= enter_s && t_s < leave_s; }
  Vec2 position(float t_s) const;  // valid path required
};

// A sensor's field of view on the floor plane: a circular sector.
struct ViewCone {
  float x_m = 0.0f;
  float y_m = 0.0f;
  float facing_deg = 0.0f;  // 0 = +x, 90 = +y
  float half_angle_deg = 15.0f;
  float range_m = 1.5f;

  const char* validate() const;
};

// Someone entering at `from` at t_start_s and walking in a straight line to
// `to` at speed_mps, leaving the room on arrival ("walk past a row").
OccupantPath walk_past(float t_start_s, Vec2 from, Vec2 to, float speed_mps, float radius_m = 0.2f);

class Occupants {
 public:
  // Returns nullptr and stores the path, or an error message (path dropped).
  const char* add(const OccupantPath& path);
  std::size_t size() const { return paths_.size(); }
  const OccupantPath& path(std::size_t i) const { return paths_.at(i); }

  // Positions of everyone present at t_s.
  std::vector<Vec2> positions(float t_s) const;

  // Distance from (x, y) to the nearest body surface (0 if inside a body),
  // kNoOccupant if nobody is present.
  float nearest_distance(float x_m, float y_m, float t_s) const;

  // Same, restricted to bodies that overlap the cone's angular sector and
  // whose surface lies within range_m; kNoOccupant if none.
  float nearest_in_view(const ViewCone& cone, float t_s) const;

 private:
  std::vector<OccupantPath> paths_;
};

}  // namespace cbla::physics
