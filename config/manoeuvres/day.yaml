# A stop-and-go day for `tractor-pitch simulate --manoeuvre config/manoeuvres/day.yaml`:
# the values of `--manoeuvre day` written out (docs/simulator.md, "Manoeuvres").
# The day starts at rest with the brakes on; each of events/2 equal cycles is 1 s at rest,
# a pull-away (traction event), 3 s rolling, a braking event held through the stop and the
# standstill. The i-th cycle takes the i-th entry of each list, cycling through them.
name: stop_and_go_day
day:
  minutes: 3.0                    # length of the day
  events: 10                      # braking plus traction events (even)
  brake_g: [-0.3, -0.5, -0.2]     # deceleration of each braking event, g
  traction_g: [0.15, 0.25]        # acceleration of each pull-away, g
  speed_m_s: [6.0, 10.0, 8.0]     # speed each pull-away aims at, m/s
