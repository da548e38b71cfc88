name: traffic-light
description: >
  Approach the crosswalk while its light is red: slow down, stop before the stop line,
  wait for green, then cross slowly.
world: full-mission
lights: {red_s: 10.0, green_s: 6.0, phase_s: 0.0}
start: {s_m: 0.3}
end: {s_m: 2.3, parked_hold_s: null}
time_limit_s: 40
expect:
  events: [crosswalk_slow, red_stop, green_go, crosswalk_done]
  max_red_light_violations: 0
  min_stop_before_line_m: 0.1
  max_crosswalk_speed_mps: 0.11
