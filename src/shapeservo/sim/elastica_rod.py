"""The PyElastica half of :class:`~shapeservo.sim.elastica_world.ElasticaWorld` (needs the
``elastica`` extra; imported only when such a world is built).

:class:`RodSystem` holds one :class:`elastica.CosseratRod` in a simulator with gravity, a
velocity damper and one constraint, :class:`_Clamps`: the first element and its two nodes
follow poses the world gives for every half step (the gripper), and, when the far end is
clamped, the last element and its two nodes stay where they started (the post). It advances
with :class:`elastica.PositionVerlet` and copies its whole state in and out (bit-identical
snapshots).
"""

from __future__ import annotations

from typing import Any

import elastica as ea
import numpy as np
from numpy.typing import NDArray

__all__ = ["RodSystem"]


class _Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    """An Elastica system collection with constraints, forcing and damping."""


class Drive:
    """What the gripper end must do during one arm substep (filled by the world).

    ``x0``, ``x1`` (2k + 1, 3) are the positions (m) of nodes 0 and 1 and ``Q`` (2k + 1, 3, 3)
    the directors (rows ``d1, d2, d3``) of element 0 at the half steps ``m hr / 2`` of the
    ``k`` rod steps of length ``hr``; ``v0``, ``v1`` (3,) and ``omega`` (3,, material frame)
    the (constant) rates over the substep. ``far_x``, ``far_Q`` are the clamped far end.
    """

    def __init__(self) -> None:
        self.half = 1.0
        self.x0: NDArray[np.float64] | None = None
        self.x1: NDArray[np.float64] = np.zeros((1, 3))
        self.Q: NDArray[np.float64] = np.zeros((1, 3, 3))
        self.v0 = np.zeros(3)
        self.v1 = np.zeros(3)
        self.omega = np.zeros(3)
        self.far_x: NDArray[np.float64] | None = None  # (3, 2): nodes -2, -1
        self.far_Q: NDArray[np.float64] | None = None  # (3, 3): element -1


class _Clamps(ea.ConstraintBase):
    """Drive the gripper end from :class:`Drive`; hold the far end (see module docstring)."""

    def __init__(self, *args: Any, drive: Drive, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.drive = drive

    def constrain_values(self, system: Any, time: np.float64) -> None:
        d = self.drive
        if d.x0 is not None:
            m = min(max(round(float(time) / d.half), 0), d.x0.shape[0] - 1)
            pos = system.position_collection
            pos[:, 0] = d.x0[m]
            pos[:, 1] = d.x1[m]
            system.director_collection[..., 0] = d.Q[m]
        if d.far_x is not None:
            system.position_collection[:, -2:] = d.far_x
            system.director_collection[..., -1] = d.far_Q

    def constrain_rates(self, system: Any, time: np.float64) -> None:
        d = self.drive
        vel = system.velocity_collection
        vel[:, 0] = d.v0
        vel[:, 1] = d.v1
        system.omega_collection[:, 0] = d.omega
        if d.far_x is not None:
            vel[:, -2:] = 0.0
            system.omega_collection[:, -1] = 0.0


class _RateDamper(ea.DamperBase):
    """``v <- f v``, ``omega <- f omega`` after every step, ``f = exp(-c hr)`` (set by the
    world for the current step length)."""

    def __init__(self, *args: Any, factor: NDArray[np.float64], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.factor = factor  # shape (1,), shared with RodSystem

    def dampen_rates(self, system: Any, time: np.float64) -> None:
        f = self.factor[0]
        system.velocity_collection *= f
        system.omega_collection *= f


class RodSystem:
    """A Cosserat rod in an Elastica simulator (see module docstring).

    Parameters
    ----------
    vertices : ndarray (n + 1, 3)
        Initial node positions (m), gripper end first; the rest shape is straight with
        element lengths ``length / n``.
    directors : ndarray (3, 3, n)
        Initial directors (Elastica layout: ``directors[i, :, e]`` is ``d_{i+1}`` of element
        ``e``), ``d3`` along the element.
    length, radius, mass : float
        Rest length (m), radius (m), total mass (kg).
    young_modulus, shear_modulus : float
        E and G (Pa): bending ``E I``, twist ``G J``.
    stretch_scale : float
        Factor on the stretch and shear stiffnesses ``E A``, ``G A``.
    rotational_inertia : float
        Added to each element's mass moment of inertia (kg m^2, about every axis).
    gravity : float
        Acceleration (m/s^2) along world ``-z``.
    damping : float
        Rate (1/s) of the velocity damper.
    clamp_far : bool
        Hold the far end where it starts.
    """

    def __init__(
        self,
        vertices: NDArray[np.float64],
        directors: NDArray[np.float64],
        *,
        length: float,
        radius: float,
        mass: float,
        young_modulus: float,
        shear_modulus: float,
        stretch_scale: float,
        rotational_inertia: float,
        gravity: float,
        damping: float,
        clamp_far: bool,
        filter_order: int = 0,
    ) -> None:
        n = vertices.shape[0] - 1
        chord = vertices[-1] - vertices[0]
        direction = chord / np.linalg.norm(chord)
        normal = directors[0, :, 0] - np.dot(directors[0, :, 0], direction) * direction
        normal /= np.linalg.norm(normal)
        density = mass / (np.pi * radius**2 * length)
        rod = ea.CosseratRod.straight_rod(
            n,
            vertices[0].copy(),
            direction,
            normal,
            length,
            radius,
            density,
            youngs_modulus=young_modulus,
            shear_modulus=shear_modulus,
        )
        rod.position_collection[:] = vertices.T
        rod.director_collection[:] = directors
        rod.shear_matrix[:] *= stretch_scale
        if rotational_inertia > 0.0:
            J = rod.mass_second_moment_of_inertia
            J += rotational_inertia * np.eye(3)[:, :, None]
            inv = np.linalg.inv(J.transpose(2, 0, 1))
            rod.inv_mass_second_moment_of_inertia[:] = inv.transpose(1, 2, 0)
        self.damping = float(damping)
        self._factor = np.ones(1)
        self.drive = Drive()
        if clamp_far:
            self.drive.far_x = vertices[-2:].T.copy()
            self.drive.far_Q = directors[..., -1].copy()
        sim = _Simulator()
        sim.append(rod)
        sim.constrain(rod).using(_Clamps, drive=self.drive)
        if gravity > 0.0:
            sim.add_forcing_to(rod).using(
                ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -float(gravity)])
            )
        sim.dampen(rod).using(_RateDamper, factor=self._factor)
        if filter_order:
            sim.dampen(rod).using(ea.LaplaceDissipationFilter, filter_order=int(filter_order))
        sim.finalize()
        self.rod, self.sim = rod, sim
        self._stepper = ea.PositionVerlet()
        self._blocks = list(sim.final_systems())
        self._hr = -1.0

    @property
    def n_elements(self) -> int:
        """Number of elements."""
        return int(self.rod.n_elems)

    def nodes(self) -> NDArray[np.float64]:
        """Node positions (n + 1, 3), m, world frame; a copy."""
        return self.rod.position_collection.T.copy()

    def max_speed(self) -> float:
        """Largest node speed (m/s)."""
        return float(np.sqrt((self.rod.velocity_collection**2).sum(axis=0)).max())

    def advance(self, hr: float, k: int) -> None:
        """Run ``k`` PositionVerlet steps of ``hr`` seconds (the :attr:`drive` of a substep)."""
        if hr != self._hr:
            self._hr = hr
            self._factor[0] = np.exp(-self.damping * hr)
            self.drive.half = 0.5 * hr
        step, sim = self._stepper.step, self.sim
        t = np.float64(0.0)
        for j in range(k):
            t = step(sim, np.float64(j * hr), hr)
        del t

    def get_state(self) -> dict[str, NDArray[np.float64]]:
        """Every array of the simulator's memory blocks, copied (the whole future state)."""
        out = {}
        for b, block in enumerate(self._blocks):
            for name, value in vars(block).items():
                if isinstance(value, np.ndarray):
                    out[f"{b}.{name}"] = value.copy()
        return out

    def set_state(self, state: dict[str, NDArray[np.float64]]) -> None:
        """Write a :meth:`get_state` copy back in place."""
        for b, block in enumerate(self._blocks):
            for name, value in vars(block).items():
                if isinstance(value, np.ndarray):
                    value[...] = state[f"{b}.{name}"]
