name: parking
description: >
  The park sign places the slot, the painted slot is seen on the way: stop beside its centre
  and move in sideways; stay there.
world: full-mission
start: {s_m: 4.9}
end: {parked_hold_s: 1.0}
time_limit_s: 30
expect:
  events: [park_start, parked]
  park_inside: true
  max_park_lateral_error_m: 0.03
  max_park_heading_error_deg: 5.0
