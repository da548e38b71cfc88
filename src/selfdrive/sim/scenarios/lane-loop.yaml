name: lane-loop
description: >
  One lap of the track with no signs or lights: straights and four right curves
  (R 1/3, 0.5, 0.6 and 0.8 m) with the yellow line on the outside. Lane keeping only.
world: loop
start: {s_m: 0.0}
end: {s_m: 10.9, parked_hold_s: null}
time_limit_s: 100
expect:
  max_rms_lateral_error_m: 0.02
  max_lateral_error_m: 0.06
  max_lane_departures: 0
  min_distance_m: 10.8
