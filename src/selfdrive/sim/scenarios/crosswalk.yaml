name: crosswalk
description: >
  Cross the crosswalk on green: slow to 0.10 m/s before it and back to cruise speed after it.
world: full-mission
lights: {red_s: 0.0, green_s: 10.0}
start: {s_m: 0.3}
end: {s_m: 2.0, parked_hold_s: null}
time_limit_s: 30
expect:
  events: [crosswalk_slow, crosswalk_done]
  max_crosswalk_speed_mps: 0.11
