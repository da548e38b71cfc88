name: s-curves
description: >
  An open S-bend course: left and right curves of R 0.6 and 0.45 m in turn, so the yellow
  line on the robot's left is the inner edge of every left curve. Lane keeping only. The last
  straight runs on 0.5 m past the end: the camera sees the ground from 0.3 m ahead.
world:
  lane_width_m: 0.40
  line_width_m: 0.028
  route:
    - {straight: 0.8}
    - {arc: {radius_m: 0.6, angle_deg: 90}}
    - {arc: {radius_m: 0.6, angle_deg: -90}}
    - {straight: 0.4}
    - {arc: {radius_m: 0.45, angle_deg: -90}}
    - {arc: {radius_m: 0.45, angle_deg: 90}}
    - {straight: 1.6}
start: {s_m: 0.0}
end: {s_m: 5.6, parked_hold_s: null}
time_limit_s: 60
expect:
  max_rms_lateral_error_m: 0.02
  max_lateral_error_m: 0.06
  max_lane_departures: 0
  min_distance_m: 5.5
