"""Servo the simulated cable to a reachable target from camera images, with the library API.

python examples/mujoco_world.py
"""

import shapeservo.sim  # noqa: F401  (selects headless rendering before MuJoCo loads)
from shapeservo.control import make_controller
from shapeservo.features import make_features
from shapeservo.loop import LoopConfig, Task, run_episode
from shapeservo.sim import CableWorld, WorldConfig
from shapeservo.sim.targets import make_targets

config = WorldConfig(
    u_max=(0.06, 0.06, 0.08, 0.12, 0.12, 0.15), u_min=(-0.05, -0.07, -0.06, -0.1, -0.14, -0.12)
)
with CableWorld(config) as world:
    target = make_targets(None, 1, seed=0, min_rms_px=20, max_rms_px=60, world=world)[0]
    world.reset()
    features = make_features("bezier3")  # 6 features: J J^+ = I with 6 joints
    lo, hi = world.velocity_limits()
    controller = make_controller(
        "smc",
        n_features=features.dim,
        n_joints=6,
        dt=config.dt,
        u_min=tuple(lo),
        u_max=tuple(hi),
        controller_params={"eps1": 1.0, "eta1_max": 1.0},
        estimator_params={"lambda2": 9.0, "k2": 0.0, "eps2": 1.0, "deadzone": 0.003},
    )
    task = Task(
        target.centreline_px,
        features,
        target_3d=target.centreline_3d,
        truth=world,  # the simulator knows the true cable: it scores the run
    )
    episode = run_episode(world, task, controller, None, LoopConfig(duration=25.0, frame_every=0))

s = episode.summary
print(
    f"{s['initial_rms_px']:.1f} px -> {s['final_rms_px']:.2f} px, converged {s['converged']}, "
    f"saturated {100 * s['saturated_fraction']:.0f} %, limit violation {s['max_limit_violation']}"
)
assert s["max_limit_violation"] == 0.0
