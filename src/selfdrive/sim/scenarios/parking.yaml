name: parking
description: >
  Pass the park sign, then drive 0.25 m on and strafe 0.25 m right into the slot; stay there.
world: full-mission
start: {s_m: 4.9}
end: {parked_hold_s: 1.0}
time_limit_s: 30
expect:
  events: [park_start, parked]
  park_inside: true
  max_park_lateral_error_m: 0.03
  max_park_heading_error_deg: 5.0
