"""What the nodes decide, without ROS: state machines the nodes feed messages and carry out.

:mod:`~iprompt_ros.behaviour.pick_sequence`
    planner_node's picks one after another (:class:`PickSequence`).
:mod:`~iprompt_ros.behaviour.closed_loop`
    Re-planning while a pick executes, from the fruits the detections show (:class:`ClosedLoop`).
:mod:`~iprompt_ros.behaviour.plan_checks`
    What a plan must pass before the arm moves: cost, quality, plausibility, freshness.
:mod:`~iprompt_ros.behaviour.allocation`, :mod:`~iprompt_ros.behaviour.dispatch`,
:mod:`~iprompt_ros.behaviour.fruit_names`
    Two arms on one robot: who picks which fruit (:func:`allocate`), the allocator's run
    (:class:`Dispatcher`), and its fruits' names across frames of detectors that disagree.
:mod:`~iprompt_ros.behaviour.lockstep`
    The synchronous simulation's turns: whose turn it is (:class:`Schedule`) and what a turn takes
    (:class:`Inbox`).
"""

from iprompt_ros.behaviour.allocation import allocate
from iprompt_ros.behaviour.closed_loop import ClosedLoop
from iprompt_ros.behaviour.dispatch import Dispatcher
from iprompt_ros.behaviour.lockstep import Inbox, Schedule
from iprompt_ros.behaviour.pick_sequence import PickSequence
from iprompt_ros.behaviour.plan_checks import BoundedPlanner, build_planner

__all__ = ['BoundedPlanner', 'ClosedLoop', 'Dispatcher', 'Inbox', 'PickSequence', 'Schedule',
           'allocate', 'build_planner']
