"""The polytunnel's scenery in a pybullet world: the two table tops the stems hang from, and hoops.

Frames as :mod:`iprompt_ros.sim.world`'s: i along the row, j across it, k up, the arm base at the
origin. The table in front of the robot spans ``tunnel.table_near_y .. + table_width`` in y, its
twin mirrors it at -y; each top's upper face is the table-top plane ``table_top_z``. Legs and hoops
are visual only: nothing the arm does reaches them, and every body or link costs time each step.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from iprompt_ros.sim.params import TunnelParams

#: pybullet 3.2.7 crashes on createVisualShapeArray with more than 16 coloured shapes.
MAX_VISUAL_SHAPES = 16
TABLE_COLOUR = [0.45, 0.35, 0.25, 1.0]
LEG_COLOUR = [0.5, 0.5, 0.5, 1.0]
HOOP_COLOUR = [0.85, 0.85, 0.85, 1.0]


def build_tables(client: int, tunnel: TunnelParams, ground_z: float,
                 table_top_z: float) -> list[int]:
    """Create the two table tops (with their legs) along i, one each side of the robot.

    Returns their pybullet bodies, the one in front (+y) first. A top is a static box whose upper
    face lies at ``table_top_z``; its legs, down to ``ground_z``, are visuals of the top's base.
    """
    half = [0.5 * tunnel.row_length, 0.5 * tunnel.table_width, 0.5 * tunnel.table_thickness]
    leg_height = table_top_z - ground_z
    leg_half = [0.02, 0.02, 0.5 * leg_height]
    top_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    # top + legs: at most 16 coloured shapes
    legs_x = np.arange(-half[0], half[0] + 1e-9, 1.5)[:MAX_VISUAL_SHAPES - 1]
    tables = []
    for side in (1.0, -1.0):
        centre_y = side * (tunnel.table_near_y + 0.5 * tunnel.table_width)
        # Legs stand under the far edge, out of the arm's reach; visual only. Every link of a
        # body costs time each step, so the legs are visuals of the top's single base, not
        # links.
        leg_y = side * (tunnel.table_near_y + tunnel.table_width - 0.03) - centre_y
        frames = [[0.0, 0.0, 0.0]] + [
            [float(x), leg_y, -half[2] - 0.5 * leg_height] for x in legs_x
        ]
        visual = p.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(frames),
            halfExtents=[half] + [leg_half] * len(legs_x),
            visualFramePositions=frames,
            rgbaColors=[TABLE_COLOUR] + [LEG_COLOUR] * len(legs_x),
            physicsClientId=client,
        )
        tables.append(p.createMultiBody(0.0, top_col, visual,
                                        basePosition=[0.0, centre_y, table_top_z + half[2]],
                                        physicsClientId=client))
    return tables


def build_hoops(client: int, tunnel: TunnelParams, ground_z: float,
                table_top_z: float) -> list[int]:
    """Create the tunnel's hoops: half circles over the row, standing on the ground.

    Visual only (nothing reaches them), ``tunnel.hoop_spacing`` apart along i, their tops
    ``tunnel.tunnel_height`` above the table-top plane. Returns their pybullet bodies.
    """
    radius = table_top_z + tunnel.tunnel_height - ground_z
    pieces = MAX_VISUAL_SHAPES
    seg = radius * math.pi / pieces
    positions, orientations = [], []
    for k in range(pieces):
        a = math.pi * (k + 0.5) / pieces
        positions.append([0.0, radius * math.cos(a), ground_z + radius * math.sin(a)])
        # local z along the tangent
        orientations.append(p.getQuaternionFromEuler([a, 0.0, 0.0]))
    hoop = p.createVisualShapeArray(
        shapeTypes=[p.GEOM_BOX] * pieces,
        halfExtents=[[0.01, 0.01, 0.5 * seg]] * pieces,
        visualFramePositions=positions,
        visualFrameOrientations=orientations,
        rgbaColors=[HOOP_COLOUR] * pieces,
        physicsClientId=client,
    )
    return [p.createMultiBody(0.0, -1, hoop, basePosition=[float(x), 0.0, 0.0],
                              physicsClientId=client)
            for x in np.arange(-0.5 * tunnel.row_length, 0.5 * tunnel.row_length + 1e-9,
                               tunnel.hoop_spacing)]
