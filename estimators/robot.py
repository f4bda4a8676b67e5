"""The robots' own dynamics, known from calibration, removed from the kb regressions.

The paper's balance neglects each robot's inertia, viscous damping and dry friction
(Eq. cd with ẍ = ẋ = 0). Seen from the expert side these forces are indistinguishable from
the novice's: the novice robot's damping adds to the limb's, and the expert robot's
enters ``f1`` in phase with the velocity, so that a kb fit's ``b_hat`` is mostly the
robots' (on the H-MAN preset about 70 N·s/m for a 10 N·s/m limb). Given the robots'
parameters (per axis: masses ``m1``, ``m2`` in kg, viscous damping ``b1``, ``b2`` in N·s/m,
Coulomb friction levels ``coulomb1``, ``coulomb2`` in N; the simulator's ``axis.<a>``
keys), the balances with the robots' dynamics are

    f1 − (m1 ẍ1 + b1 ẋ1 + Fc1 sgn ẋ1) = k (x1 − x̂2)                           (E')
    k (x̃1 − x̂2) − (m2 d'' + b2 d' + Fc2 sgn d') = k0 (x̂2 − r) + b0 d'         (N')

(N') shifted back by δ like (N), so its robot terms are those of the received ``x̂2``.
:func:`compensated_force` gives the left side of (E') and :func:`novice_robot_force` the
robot terms of (N'); :mod:`dsest.estimators.damping` subtracts them from every
expert-side regression. The reference is not affected: ``f2`` is measured between the
limb and its robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from dsest.estimators.derivative import DEFAULT_VELOCITY_WINDOW_S, acceleration, velocity

__all__ = [
    "RobotDynamics",
    "compensated_force",
    "expert_own_force",
    "novice_own_force",
    "novice_robot_force",
    "robot_forces",
]


@dataclass(frozen=True)
class RobotDynamics:
    """One axis's robots: ``m1``, ``m2`` (kg), ``b1``, ``b2`` (N·s/m), ``coulomb1``,
    ``coulomb2`` (N), expert robot 1, novice robot 2; each finite and >= 0."""

    m1: float
    b1: float
    coulomb1: float
    m2: float
    b2: float
    coulomb2: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{f.name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The parameter names, as the simulator's ``axis.<a>`` keys."""
        return tuple(f.name for f in fields(cls))


def _own_force(
    v: np.ndarray, a: np.ndarray, mass: float, damping: float, coulomb: float
) -> np.ndarray:
    force: np.ndarray = mass * a + damping * v + coulomb * np.sign(v)
    return force


def expert_own_force(v1: np.ndarray, a1: np.ndarray, robot: RobotDynamics) -> np.ndarray:
    """The expert robot's own force ``m1 x1'' + b1 x1' + Fc1 sgn x1'`` (N, shape (n,)) from
    its velocity ``v1`` (m/s) and acceleration ``a1`` (m/s²), shape (n,)."""
    return _own_force(v1, a1, robot.m1, robot.b1, robot.coulomb1)


def novice_own_force(v2: np.ndarray, a2: np.ndarray, robot: RobotDynamics) -> np.ndarray:
    """The novice robot's own force ``m2 d'' + b2 d' + Fc2 sgn d'`` (N, shape (n,)) from the
    velocity ``v2`` (m/s) and acceleration ``a2`` (m/s²) of the received position, (n,)."""
    return _own_force(v2, a2, robot.m2, robot.b2, robot.coulomb2)


def compensated_force(
    f1: np.ndarray,
    x1: np.ndarray,
    step_s: float,
    robot: RobotDynamics,
    window_s: float = DEFAULT_VELOCITY_WINDOW_S,
) -> np.ndarray:
    """The coupling force at the expert robot (N, shape (n,)): ``f1`` minus the expert
    robot's inertia, damping and Coulomb friction (left side of (E')).

    ``f1`` (N) and ``x1`` (m), shape (n,), sampled every ``step_s`` seconds; derivatives
    by :mod:`dsest.estimators.derivative` with window ``window_s`` (s).
    """
    own = expert_own_force(
        velocity(x1, step_s, window_s), acceleration(x1, step_s, window_s), robot
    )
    compensated: np.ndarray = np.asarray(f1, dtype=np.float64) - own
    return compensated


def novice_robot_force(
    x2_hat: np.ndarray,
    v2_hat: np.ndarray,
    step_s: float,
    robot: RobotDynamics,
    window_s: float = DEFAULT_VELOCITY_WINDOW_S,
) -> np.ndarray:
    """The novice robot's own force in (N'), ``m2 d'' + b2 d' + Fc2 sgn d'`` (N, shape (n,)).

    ``x2_hat`` (m) and its velocity ``v2_hat`` (m/s), shape (n,), every ``step_s`` s.
    """
    return novice_own_force(v2_hat, acceleration(x2_hat, step_s, window_s), robot)


def robot_forces(
    f1: np.ndarray,
    x1: np.ndarray,
    x2_hat: np.ndarray,
    v2_hat: np.ndarray,
    step_s: float,
    robot: RobotDynamics,
    window_s: float = DEFAULT_VELOCITY_WINDOW_S,
) -> tuple[np.ndarray, np.ndarray]:
    """``(compensated_force(...), novice_robot_force(...))`` of a whole trial (N, shape
    (n,)): what the expert-side kb regressions take off the balance (E') and (N')."""
    return (
        compensated_force(f1, x1, step_s, robot, window_s),
        novice_robot_force(x2_hat, v2_hat, step_s, robot, window_s),
    )
