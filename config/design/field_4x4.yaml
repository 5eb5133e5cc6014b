# A duty cycle of the paper tractor (4x4, brakes on the hubs) for `tractor-pitch design`.
# Each point: accel_g (g, paper sign: negative braking, positive traction), weight (e.g. the
# hours a season spends there), optionally driveline 4x4|4x2, brakes hub|body|rear, implement
# (none, a name under implements:, or a mapping), bf_over_br and alpha where known (else a 4x2
# takes them from its brakes and a 4x4 from the simulator), build_up_s (--objective peak).
name: field and road work, paper tractor
implements:
  mounted_plough: {mass_kg: 900.0, x_m: -1.3, height_m: 0.7, pitch_inertia_kg_m2: 400.0}
points:
  - {name: hard stop, accel_g: -0.5, weight: 1.0, bf_over_br: 2.13, alpha: 1.36}
  - {name: road braking, accel_g: -0.3, weight: 4.0}
  - {name: gentle braking, accel_g: -0.15, weight: 6.0}
  - {name: plough braking, accel_g: -0.2, weight: 2.0, implement: mounted_plough}
  - {name: pull away, accel_g: 0.2, weight: 3.0}
  - {name: plough pull, accel_g: 0.1, weight: 8.0, implement: mounted_plough}
