# The paper's farm tractor: Gobbi, Mastinu, Previati, J. Terramechanics 56 (2014), Table 1.
#
# A ROS 2 parameter file. `/**` applies to every node, so the same file configures
#   ros2 run tractor_pitch_ros pitch_estimator --ros-args --params-file config/paper_tractor.yaml
# and every CLI (`tractor-pitch line|simulate|analyze --config FILE`; the default is this file).
# SI units throughout (m, kg, N, s, rad); ratios are dimensionless.
#
# Readings of Table 1 (so that the paper's Tables 2-4 come out):
# - "Front suspension stiffness 50,000 N/m" and "damping 10,000 Ns/m" are read as per wheel
#   station. Eq. (6) needs the axle value k_f between the front wheel centre and the body, so
#   k_f = 2 x 50,000 = 100,000 N/m and r_f = 2 x 10,000 = 20,000 N s/m. With this reading
#   Eq. (9) gives 0.19/0.32 deg (brakes on hubs, -0.3/-0.5 g, horizontal arms) against the
#   paper's 0.20/0.33 deg; reading 50,000 N/m as the axle value would double every pitch angle
#   of Table 2.
# - "Ratio between the front and rear brake torque 0.5" is the torque at the brakes, which sit
#   ahead of the hub reductions: the force ratio is 0.5 (tau_r/tau_f)(R_r/R_f) = 0.5265, and
#   Eq. (10) then gives h_sf = 585.4 mm (Table 2: 584.7), Eq. (18) 678.3 mm (Table 2: 677.6).
#
# Values Table 1 lacks:
# - cg_to_front_axle_m (l_f of Eq. (39)) is not given. Table 4 prints 0.36/0.60 deg of tyre
#   pitch at -0.3/-0.5 g, but Eq. (39) with its k_tf, k_tr reaches at most 0.30/0.50 deg for
#   any l_f in the wheelbase; that maximum is at l_f = l k_tr / (k_tf + k_tr) = 1.1345 m, which
#   is what is shipped. There Eq. (39) equals the exact load-transfer pitch
#   m|x''|h (1/(2 k_tf) + 1/(2 k_tr)) / l^2, and the static front axle load is 45 % of the
#   weight, plausible for a ballasted tractor. The multibody column of Table 4 (0.34/0.56 deg)
#   lies between the two.
# - front_tyre_stiffness_n_m, rear_tyre_stiffness_n_m: k_tf, k_tr from Table 4's caption,
#   per tyre (Eq. (39) counts two tyres per axle).
# - front_wheel_inertia_kg_m2, rear_wheel_inertia_kg_m2: the paper takes the wheels massless;
#   6 and 25 kg m^2 per wheel (the rear with its share of the driveline) are typical of a
#   2.5 t tractor. Their spin deceleration adds load transfer and takes a share of the hub
#   torques; set both to 0 for the paper's idealisation (the simulator needs them > 0).
# - pole_height_m: the actual pole A; 0.45 m (= R_f) is the "horizontal arm" of Tables 2-4.
/**:
  ros__parameters:
    # Body (Table 1)
    mass_kg: 2500.0                     # m
    pitch_inertia_kg_m2: 2000.0         # J
    wheelbase_m: 2.08                   # l
    cg_height_m: 0.84                   # h
    cg_to_front_axle_m: 1.1345          # l_f, see above (l_r = l - l_f = 0.9455 m)
    # Wheels and tyres
    front_wheel_radius_m: 0.45          # R_f
    rear_wheel_radius_m: 0.66           # R_r = h_sr
    front_tyre_stiffness_n_m: 250000.0  # k_tf, one tyre (Table 4)
    rear_tyre_stiffness_n_m: 300000.0   # k_tr, one tyre (Table 4)
    front_wheel_inertia_kg_m2: 6.0      # one wheel, see above
    rear_wheel_inertia_kg_m2: 25.0      # one wheel with its share of the rear driveline
    # Front suspension: axle values, twice Table 1's per-station entries (see above)
    front_suspension_stiffness_n_m: 100000.0  # k_f
    front_suspension_damping_n_s_m: 20000.0   # r_f
    pole_distance_m: 0.5                # l_sf (Table 1)
    pole_height_m: 0.45                 # h_sf of the actual pole: horizontal arm
    suspension_type: independent        # independent | rigid_axle (h_0 = 0, Section 5)
    # Driveline (Table 1)
    driveline: 4x4                      # 4x4 (no centre differential) | 4x2 (rear drive)
    front_hub_ratio: 0.2063492063       # tau = 13/63
    rear_hub_ratio: 0.1481481481        # 12/81
    front_rear_gear_ratio: 1.0624
    front_wheel_lead: 1.009             # front/rear wheel speed ratio
    # Brakes (Section 4)
    brake_location: hub                 # hub (ahead of the reduction) | body | rear (only)
    brake_ratio_front_rear: 0.5         # torque at the brakes, front/rear
    # Implement rigidly attached to the body (Section 2); mass 0 means none
    implement_mass_kg: 0.0
    implement_x_m: -1.0                 # CG forward of the rear axle (negative: behind)
    implement_height_m: 0.8
    implement_pitch_inertia_kg_m2: 0.0
    # Active front suspension (issue #14): a force actuator in parallel with k_f, r_f, positive
    # lifting the body's front; without a command its force is 0 (a passive tractor)
    front_actuator_bandwidth_hz: 8.0      # first-order bandwidth
    front_actuator_delay_s: 0.002         # transport delay
    front_actuator_force_limit_n: 15000.0   # +- force limit
    front_actuator_rate_limit_n_s: 100000.0  # rate limit
