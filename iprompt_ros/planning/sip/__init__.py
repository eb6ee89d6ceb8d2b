"""The Stochastically-driven Interactive Planner, SIP: which neighbours to push, where, how far.

:func:`plan_pushes` runs the strategy ``sip.strategy`` names: ``paper``, Algorithm 1 as printed
(:mod:`~iprompt_ros.planning.sip.paper`), or ``geometric`` (the default), the neighbours the
funnel's swept volume meets (:mod:`~iprompt_ros.planning.sip.geometric`). Both return a
:class:`SIPResult` of :class:`Push` es and :class:`Passage` s
(:mod:`~iprompt_ros.planning.sip.results`). A new strategy is a module here with a function
returning a :class:`SIPResult`, a branch in
:func:`plan_pushes` and a choice of ``sip.strategy`` (``SIPParams``, iprompt_ros/config/params.py).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from iprompt_ros.config.params import GripperParams, SIPParams
from iprompt_ros.errors import TargetError
from iprompt_ros.planning.scene import Scene
from iprompt_ros.planning.sip.geometric import geometric_pushes, occlusion_margins
from iprompt_ros.planning.sip.paper import paper_pushes
from iprompt_ros.planning.sip.results import (Decision, Passage, Push, SIPResult, pushed_pose,
                                              stem_occludes)


def plan_pushes(
    scene: Scene,
    target_id: str,
    gripper: GripperParams,
    sip: SIPParams,
    approach_offset: float = 0.1,
    reachable: Callable[[np.ndarray], np.ndarray] | None = None,
) -> SIPResult:
    """Decide the pushes for ``target_id`` in ``scene``: which fruits, where, how far.

    ``sip.strategy`` ``'paper'`` runs Algorithm 1 as printed (S_d, SubsetOPT, d_theta);
    ``'geometric'`` pushes exactly the fruits that enter the funnel's final approach (see
    :func:`iprompt_ros.planning.sip.geometric.geometric_pushes`), which needs ``approach_offset``
    (p_bs under the target, m) and ``reachable``, a callable telling for points (n, 3) whether the
    arm reaches each (None: all are).

    Raises
    ------
    TargetError
        The target is not in the scene, or is not ripe.
    """
    if sip.strategy == 'geometric':
        return geometric_pushes(scene, target_id, gripper, sip, approach_offset, reachable)
    return paper_pushes(scene, target_id, gripper, sip)


__all__ = ['Decision', 'Passage', 'Push', 'SIPResult', 'geometric_pushes', 'occlusion_margins',
           'paper_pushes', 'plan_pushes', 'pushed_pose', 'stem_occludes', 'TargetError']
