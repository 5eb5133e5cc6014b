# The paper's 4x4 braking pair (Table 3: 100 % at 387.7 mm for -0.3 g, 350.0 mm for -0.5 g,
# l_sf = 0.5 m). B_f/B_r and alpha are those its analytic rows imply (README, Table 3).
points:
  - {name: -0.3 g, accel_g: -0.3, weight: 1.0, bf_over_br: 1.4561, alpha: 1.0294}
  - {name: -0.5 g, accel_g: -0.5, weight: 2.0, bf_over_br: 2.1362, alpha: 1.3625}
