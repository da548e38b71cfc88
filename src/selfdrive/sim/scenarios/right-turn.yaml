name: right-turn
description: >
  At the intersection the yellow line carries straight on; the right-turn sign before it
  makes the robot take the right turn and pick up the new road's line.
world: full-mission
start: {s_m: 1.8}
end: {s_m: 3.8, parked_hold_s: null}
time_limit_s: 40
expect:
  events: [right_turn, right_turn_done]
  right_turn_taken: true
