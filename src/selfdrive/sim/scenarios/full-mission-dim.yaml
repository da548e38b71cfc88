name: full-mission-dim
description: >
  The full mission in dim light (60 % brightness), with the line thresholds a user calibrated for it (yellow L from 100, white L from 120).
world: full-mission
# red when the robot reaches the crosswalk (about t = 7.4 s), green from t = 12.5 s
lights: {red_s: 6.0, green_s: 6.0, phase_s: 5.5}
start: {s_m: 0.0}
disturbances: {gain: 0.6}
config:
  lane: {lab_min: [100, 100, 160], white_lab_min: [120, 108, 100]}
end: {parked_hold_s: 1.0}
time_limit_s: 150
expect:
  events: [crosswalk_slow, red_stop, green_go, crosswalk_done, right_turn, right_turn_done, park_start, parked]
  max_rms_lateral_error_m: 0.02
  max_lateral_error_m: 0.06
  max_lane_departures: 0
  max_red_light_violations: 0
  min_stop_before_line_m: 0.1
  max_crosswalk_speed_mps: 0.11
  right_turn_taken: true
  park_inside: true
  max_park_lateral_error_m: 0.03
  max_park_heading_error_deg: 5.0
