# The JetAuto program's sign reactions, fitted to the built-in mat (for comparisons):
#   selfdrive suite --generate 50 --kind mission --config examples/original-reactions.yaml
# The crosswalk counts as near in a band of rows fitted to the simulated camera, the right
# turn starts 1.35 m after the sign first looks big (where the built-in mat's corner is) on a
# fixed 1/3 m arc, red is obeyed in the first 0.15 m of the slow-down, and the park is the
# lesson's fixed 0.25 m forward and 0.25 m right. The default (signs.reactions: auto with the
# geometric law) measures all of this on the ground instead: docs/architecture.md.
signs:
  reactions: original
  crosswalk_band: [0.77, 0.83]
  crosswalk_distance_m: 0.65
  right_delay_m: 1.35
  right_turn_radius_m: 0.3333
  red_window_m: 0.15
