"""The paper's SMC on an analytic nonlinear plant: learn J online, converge under saturation.

python examples/analytic_plant.py
"""

import numpy as np

from shapeservo.control import IntegralSMC, SMCConfig
from shapeservo.estimation import explore_jacobian, make_estimator
from shapeservo.plants import NonlinearPlant

dt = 1 / 30
plant = NonlinearPlant(n_features=6, n_joints=6, dt=dt, seed=7)
u_max = (0.15, 0.15, 0.2, 0.25, 0.25, 0.3)  # rad/s, asymmetric limits
u_min = (-0.12, -0.2, -0.15, -0.22, -0.3, -0.25)

config = SMCConfig(u_min=u_min, u_max=u_max, dt=dt, eps1=0.05)  # erf saturation, anti-windup
controller = IntegralSMC(config, make_estimator("paper", 6, 6, dt=dt, lambda2=10.0, deadzone=0.005))

s = plant.reset()
J0 = explore_jacobian(lambda u, t: plant.step(u, t), plant.measure, u_min, u_max)
target = plant.features([1.2, -1.0, 0.8, 1.5, -1.4, 1.0])
controller.reset(s, target, J0)

saturated = 0
for _ in range(600):
    out = controller.step(s)
    saturated += bool(np.any((out.v > u_max) | (out.v < u_min)))  # command beyond a limit
    assert np.all(out.u >= u_min) and np.all(out.u <= u_max)
    s = plant.step(out.u)

error = np.linalg.norm(s - target)
print(f"final feature error {error:.2e} after 20 s; saturated {saturated / 6:.0f} % of the steps")
assert error < 1e-2
