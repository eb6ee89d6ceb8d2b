"""A re-plan that starts where the arm is and as fast as it moves.

A plan is made from a point at rest: its joint trajectory starts with the planner's velocity, not
the arm's. Sent mid-motion as a re-plan, the controller splices it on from the arm's actual state
(joint_trajectory_controller's semantics), and the jump from the arm's velocity to the plan's
second sample asked for more effort than the joints have: 142-226 N on ``scara_z_joint`` at t = 0
against 120 N, and the controller refused the goal.

:func:`start_from_state` adds to the plan's joint trajectory a correction that starts at the arm's
offset in position and velocity and dies out, smoothly, over ``blend_time``: the cubic Hermite
polynomial ``c(s) = e0 h00(s) + T de0 h10(s)``, ``s = t / T``, with
``h00 = 2 s^3 - 3 s^2 + 1`` and ``h10 = s^3 - 2 s^2 + s``. At t = 0 the trajectory is the arm's
state; from ``T`` on it is the plan. The extra acceleration at the start is ``-4 de0 / T`` (and
``-6 e0 / T^2``): 0.3 m/s on z blended over 0.25 s asks 4.8 m/s^2.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from iprompt_ros.errors import ShapeError
from iprompt_ros.planning.kinematics import ScaraKinematics
from iprompt_ros.planning.picking import Plan


def hermite_correction(times: np.ndarray, offset: np.ndarray, rate: np.ndarray,
                       blend_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the correction's value, rate and second derivative at ``times (n,)``, each (n, 3).

    It starts at ``offset (3,)`` with ``rate (3,)`` and is 0, with zero rate, from ``blend_time``
    on.
    """
    s = np.clip(np.asarray(times, dtype=float) / blend_time, 0.0, 1.0)[:, None]
    inside = (np.asarray(times, dtype=float) < blend_time)[:, None]
    offset, rate, T = np.asarray(offset, float), np.asarray(rate, float), float(blend_time)
    value = offset * (2 * s ** 3 - 3 * s ** 2 + 1) + T * rate * (s ** 3 - 2 * s ** 2 + s)
    first = offset * (6 * s ** 2 - 6 * s) / T + rate * (3 * s ** 2 - 4 * s + 1)
    second = offset * (12 * s - 6) / T ** 2 + rate * (6 * s - 4) / T
    return value * inside, first * inside, second * inside


def start_from_state(plan: Plan, joint_position: np.ndarray, joint_velocity: np.ndarray,
                     blend_time: float, kinematics: ScaraKinematics) -> Plan:
    """Return ``plan`` starting at the arm's state ``joint_position, joint_velocity (3,)``.

    The joint trajectory is corrected over ``min(blend_time, plan.duration)`` s
    (:func:`hermite_correction`), the Cartesian path recomputed from it; joint positions stay
    within the kinematics' limits. ``blend_time`` 0, or an arm at the plan's start at its
    velocity, returns ``plan`` itself.
    """
    q0 = np.asarray(joint_position, dtype=float).reshape(-1)
    v0 = np.asarray(joint_velocity, dtype=float).reshape(-1)
    if q0.shape != (3,) or v0.shape != (3,) or not (np.isfinite(q0).all()
                                                    and np.isfinite(v0).all()):
        raise ShapeError('the arm\'s joint position and velocity must be finite, shape (3,)')
    offset = q0 - plan.joint_positions[0]
    rate = v0 - plan.joint_velocities[0]
    duration = float(plan.times[-1] - plan.times[0])
    blend = min(float(blend_time), duration)
    if blend <= 0.0 or not (np.any(offset) or np.any(rate)):
        return plan
    value, first, second = hermite_correction(plan.times - plan.times[0], offset, rate, blend)
    positions = np.clip(plan.joint_positions + value, kinematics.lower, kinematics.upper)
    cartesian = kinematics.forward(positions)
    return dataclasses.replace(plan, joint_positions=positions,
                               joint_velocities=plan.joint_velocities + first,
                               joint_accelerations=plan.joint_accelerations + second,
                               positions=cartesian, start=cartesian[0])
