"""A pick's end from the controller's result and the gripper's report (behaviour/pick_outcome)."""

from iprompt_ros.behaviour.pick_outcome import (CONTROLLER_FAILED, GRIPPER_SILENT, MISSED,
                                                SUCCESSFUL, GripperEvent, GripperReports,
                                                pick_end)


def test_a_finished_trajectory_is_a_pick_only_when_the_gripper_cut_the_fruit():
    cut = GripperEvent(3.0, 'cut', 'into the punnet')
    missed = GripperEvent(3.0, 'missed', 'no fruit entered the funnel')
    assert pick_end(True, 'SUCCESSFUL', cut).error_code == SUCCESSFUL
    end = pick_end(True, 'SUCCESSFUL', missed)
    assert (end.error_code, end.gripper_outcome, end.cut) == (MISSED, 'missed', False)
    assert 'no fruit entered the funnel' in end.message and 'SUCCESSFUL' in end.message
    assert pick_end(True, 'SUCCESSFUL', None).error_code == GRIPPER_SILENT


def test_the_controller_decides_first_and_alone_without_a_gripper():
    failed = pick_end(False, 'ABORTED (error_code PATH_TOLERANCE_VIOLATED)',
                      GripperEvent(1.0, 'cut'))
    assert failed.error_code == CONTROLLER_FAILED and 'PATH_TOLERANCE' in failed.message
    alone = pick_end(True, 'SUCCESSFUL', None, gripper=False)
    assert alone.cut and 'gripper_timeout is 0' in alone.message


def test_a_late_report_of_the_last_pick_is_not_taken_for_the_next():
    reports = GripperReports()
    reports.add(GripperEvent(4.0, 'cut'))           # the last pick's, come late
    assert reports.of_pick(5.0) is None
    reports.add(GripperEvent(6.5, 'missed'))
    assert reports.of_pick(5.0).outcome == 'missed'
    assert reports.of_pick(4.0).outcome == 'cut'
