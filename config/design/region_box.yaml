# Packaging of the front suspension: where the longitudinal pole A may lie, m.
# A box, l_sf_m: [min, max] and h_sf_m: [min, max] (min = max fixes that coordinate), or a
# polygon: [[l_sf_m, h_sf_m], ...] with the vertices in order around the outline.
l_sf_m: [0.35, 0.80]
h_sf_m: [0.25, 0.60]
