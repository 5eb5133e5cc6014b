# A torque-profile manoeuvre through standstill: brake to a stop from 8 m/s, hold the brakes
# for 6 s at rest, release them as the drive torque builds up, pull away, brake again.
# Torques are axle totals: brakes at the brakes (ahead of the hub reductions), drive at the
# rear hub inputs; piecewise linear between the knots, held outside them.
name: stop_and_go
initial_speed_m_s: 8.0
duration_s: 30.0
stop_speed_m_s: 0.0            # 0: run the whole duration (through the standstill)
profile:
  time_s:         [0.0, 2.0, 2.3, 11.0, 11.3, 17.0, 17.3, 20.0, 20.3, 30.0]
  front_brake_nm: [0, 0, 300, 300, 0, 0, 0, 0, 300, 300]
  rear_brake_nm:  [0, 0, 600, 600, 0, 0, 0, 0, 600, 600]
  drive_nm:       [0, 0, 0, 0, 900, 900, 0, 0, 0, 0]
