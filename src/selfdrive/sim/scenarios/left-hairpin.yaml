name: left-hairpin
description: >
  A straight, a 180-degree left hairpin of R 0.4 m and a straight back: the tightest left
  curve of the built-ins, with the yellow line on the inside. Lane keeping only. The straight
  back runs on 0.5 m past the end: the camera sees the ground from 0.3 m ahead.
world:
  lane_width_m: 0.40
  line_width_m: 0.028
  route:
    - {straight: 1.2}
    - {arc: {radius_m: 0.4, angle_deg: 180}}
    - {straight: 1.6}
start: {s_m: 0.0}
end: {s_m: 3.55, parked_hold_s: null}
time_limit_s: 45
expect:
  max_rms_lateral_error_m: 0.02
  max_lateral_error_m: 0.06
  max_lane_departures: 0
  min_distance_m: 3.5
