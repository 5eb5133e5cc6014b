# The pole may lie behind the front axle under the engine sump: a polygon in (l_sf, h_sf), m.
polygon:
  - [0.30, 0.25]
  - [0.90, 0.25]
  - [0.90, 0.45]
  - [0.55, 0.60]
  - [0.30, 0.60]
