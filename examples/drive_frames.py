"""Use selfdrive as a library: render a few frames in the simulator and step the core on them.

    python examples/drive_frames.py

The same three calls drive a real robot: observe_lane on the camera frame, your detector's
detections, and Driver.step with the frame's time.
"""

from __future__ import annotations

from selfdrive import Detection, Driver, load_config, observe_lane
from selfdrive.sim.render import Renderer
from selfdrive.sim.world import World, default_full_mission_spec

cfg = load_config()  # the defaults; load_config("examples/selfdrive.yaml") reads a file
driver = Driver(cfg)
world = World.from_spec(default_full_mission_spec())
renderer = Renderer(world)

state = driver.initial_state(t_s=0.0)
for i in range(5):
    t_s = i / 30.0
    pose = world.route.pose_at(0.15 * t_s)  # pretend the robot drives the centre line
    frame = renderer.render(pose, t_s)
    lane = observe_lane(frame, cfg.lane)
    detections = (Detection("green", (560.0, 40.0, 590.0, 100.0), 0.92),)
    state, cmd, debug = driver.step(state, lane, detections, t_s)
    print(f"t={t_s:.3f}s line found={lane.found} x={lane.max_x_px:.0f}px -> "
          f"vx={cmd.vx_mps:.2f} m/s wz={cmd.wz_radps:+.3f} rad/s ({debug.mode.value}: {debug.reason})")
