"""shapeservo: vision-based shape servoing of deformable linear objects.

A camera watches a cable held by a 6-DOF arm; shapeservo extracts its centreline, reduces it
to a few shape features, learns the deformation Jacobian online and drives the joint
velocities with an integral sliding mode controller under asymmetric velocity limits.
"""

from __future__ import annotations

__version__ = "0.1.0"

from shapeservo import _moved

_moved.install()  # old module paths (before the bench/episode/perf packages) still import
