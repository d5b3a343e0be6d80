"""The first servoing run in a lab: teach the target by example, then servo to it.

    python examples/lab_first_run.py                     # the simulated UR controller
    python examples/lab_first_run.py examples/lab.toml 0.1,-0.05,0.1,0.2,0,0   # a real arm

1. the arm moves (moveJ) from home by the joint offsets given (rad), the camera takes its
   picture and perception gives the target centreline: the target is a shape the arm can
   reach, seen by the same camera and perception that will servo to it;
2. the arm goes home and the initial Jacobian is explored by small moves of each joint;
3. the loop servos the cable to the target; the arm stops on every way out of it.

Run it first with ``dry_run = true`` in the [world] table (nothing moves; the commands are
logged), see docs/lab.md.
"""

import sys

import numpy as np

import shapeservo.sim  # noqa: F401  (selects headless rendering before MuJoCo loads)
from shapeservo.episode import parts
from shapeservo.experiments.config import load_config
from shapeservo.loop import ImagePerception, Task, run_episode
from shapeservo.robot.interface import ground_truth_of

# a configuration file, then the joint offsets; anything else (the test suite's own
# arguments when it runs the examples) runs the simulated controller
args = sys.argv[1:] if sys.argv[1:] and sys.argv[1].endswith((".toml", ".yaml", ".json")) else []
path = args[0] if args else None
offset = np.array(
    [float(x) for x in args[1].split(",")] if len(args) > 1 else (0.12, -0.06, 0.1, 0.25, 0, 0)
)
config = load_config(path, world_factory=None if path else "ur-sim").with_overrides(
    loop_duration=30.0, loop_frame_every=0
)
world = config.factory(config.world, config.world_params)
try:
    cam = config.loop.camera
    world.reset()
    world.set_joint_positions(np.array(world.config.q_home) + offset)  # 1. teach
    look = ImagePerception(config.loop.n_points, perception=config.perception)
    seen = look(world.render(cam), world)
    if seen.centreline is None:
        raise SystemExit(f"perception cannot see the target: {seen.status}")
    truth = ground_truth_of(world)  # a simulated arm's; a real arm has none: judged as seen
    target_px = seen.centreline if truth is None else truth.centreline_px(cam)
    world.reset()  # 2. home (the loop explores the initial Jacobian first)
    fmap = parts.features(config)
    lo, hi = world.velocity_limits()
    controller = parts.controller(config, fmap.dim, lo, hi, world.dt)
    perceiver = parts.image_perceiver(config, start_hint=seen.centreline[0])
    task = Task(target_px, fmap, target_measured=seen.centreline, truth=truth)
    episode = run_episode(world, task, controller, perceiver, config.loop)  # 3. servo
finally:
    world.close()

s = episode.summary
print(
    f"{world!r}: converged {s['converged']} (stopped by {s['stopped_by']}), "
    f"{s['initial_rms_px']:.1f} -> {s['final_rms_px']:.2f} px, "
    f"deadline misses {s.get('deadline_misses', 0)}"
)
if world.config.dry_run:  # nothing moved: the target is the start shape; read the commands
    u = np.array([c for _, c in world.commands])
    print(f"dry run: {len(u)} commands logged, largest |u| per joint {np.abs(u).max(0).round(3)}")
