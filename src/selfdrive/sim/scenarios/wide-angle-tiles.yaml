name: wide-angle-tiles
description: >
  A small robot on a tile track no one here designed: a 0.22 m lane with a dashed yellow
  centre line (6 cm dashes, 9 cm gaps) and a solid white edge, curves of R 0.2 m both ways
  (five left, one right), seen by a wide, low camera (91 deg, 0.11 m up, pitched 19 deg).
  The driver's config states only the camera and the lane width. 60 s of lane keeping
  (over a lap): the speed must drop in the curves (0.15 m/s would need 0.75 rad/s of the
  0.8 limit), and no departure.
world:
  lane_width_m: 0.22
  line_width_m: 0.02
  closed: true
  yellow_dash: {dash_m: 0.06, gap_m: 0.09}
  route:
    - {straight: 1.4}
    - {arc: {radius_m: 0.2, angle_deg: 90}}
    - {straight: 1.2}
    - {arc: {radius_m: 0.2, angle_deg: 90}}
    - {straight: 0.6}
    - {arc: {radius_m: 0.2, angle_deg: 90}}
    - {straight: 0.5}
    - {arc: {radius_m: 0.2, angle_deg: -90}}
    - {straight: 0.4}
    - {arc: {radius_m: 0.2, angle_deg: 90}}
    - {straight: 0.3}
    - {arc: {radius_m: 0.2, angle_deg: 90}}
camera: {hfov_deg: 91, height_m: 0.11, pitch_deg: 19}
config:
  camera: {hfov_deg: 91, height_m: 0.11, pitch_deg: 19}
  lane: {width_m: 0.22}
start: {s_m: 0.2}
end: {s_m: null, parked_hold_s: null}
time_limit_s: 60
expect:
  max_rms_lateral_error_m: 0.02
  max_lateral_error_m: 0.06
  max_median_lateral_error_m: 0.015
  max_p95_lateral_error_m: 0.04
  max_lane_departures: 0
  min_distance_m: 7.0
