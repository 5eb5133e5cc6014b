# The paper's pole distance l_sf = 0.5 m fixed (min = max): only the pole height is designed.
l_sf_m: [0.5, 0.5]
h_sf_m: [0.0, 1.0]
