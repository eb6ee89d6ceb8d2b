"""Evaluation: I-ProMP against no pushing and a vertical approach, pick by pick.

This is the library; its command line is ``iprompt-evaluate`` (:mod:`iprompt_ros.cli.evaluate`),
and docs/evaluation.md explains the figures.

:mod:`~iprompt_ros.evaluation.in_process`
    A pick in the simulation without ROS (:func:`evaluate_pick`), the modes, what a clean pick is.
:mod:`~iprompt_ros.evaluation.picks`
    What is picked: the scenes and one :class:`~iprompt_ros.evaluation.picks.PickSpec` per ripe
    fruit.
:mod:`~iprompt_ros.evaluation.results`
    A row per pick, whether it is clean and why not; results.csv and the tables of results.md.
:mod:`~iprompt_ros.evaluation.lane`
    One mode over ROS: its nodes as processes on a domain of their own, every pick through them.
:mod:`~iprompt_ros.evaluation.lane_graph`, :mod:`~iprompt_ros.evaluation.lane_goals`
    A lane's nodes (started, restarted) and its waits; its goals (ended, or canceled).
:mod:`~iprompt_ros.evaluation.engines`, :mod:`~iprompt_ros.evaluation.journal`
    Where in-process picks run (a local pool, Ray tasks), and their journal on disk (``--resume``).
:mod:`~iprompt_ros.evaluation.runs`
    Every pick in every mode: over ROS (lanes in threads) or in process (worker processes).

The in-process API is importable from here, as before the package was split.
"""

from iprompt_ros.evaluation.engines import evaluate_in_process
from iprompt_ros.evaluation.in_process import (KNOCK_TOLERANCE, PickEvaluation, PickNotRun,
                                               ShuffledDetections, clean_pick, evaluate_pick,
                                               named_by_order, run_closed_loop)
from iprompt_ros.evaluation.picks import ALL_MODES, CLOSED_LOOP, MODES

__all__ = ['ALL_MODES', 'CLOSED_LOOP', 'KNOCK_TOLERANCE', 'MODES', 'PickEvaluation', 'PickNotRun',
           'ShuffledDetections', 'clean_pick', 'evaluate_in_process', 'evaluate_pick',
           'named_by_order', 'run_closed_loop']
