"""Parameters: the YAML file is the one source, every field is declared with a description and range."""

import dataclasses

import pytest

from iprompt_ros.errors import ParameterError
from iprompt_ros.params import GROUPS, PlannerParams, describe, load_parameter_file
from iprompt_ros.resources import config_path

PARAMS = PlannerParams.default()


def test_defaults_are_the_papers_and_the_authors():
    assert PARAMS.arm.link1_length == 0.210 and PARAMS.arm.link2_length == 0.1407
    assert PARAMS.arm.gripper_length == 0.0893
    assert PARAMS.gripper.opening_radius == 0.03 and PARAMS.gripper.fruit_radius_max == 0.015
    pp = PARAMS.promp
    assert (pp.mp1_n_basis, pp.mp2_n_basis, pp.switch_time, pp.duration) == (4, 5, 0.85, 1.0)
    assert (PARAMS.demos.n_nominal, PARAMS.demos.n_samples, PARAMS.demos.end_std) == (10, 10, 1e-3)
    assert PARAMS.sip.cluster_radius == 0.05 and PARAMS.promp.approach_offset == 0.1


def test_every_yaml_value_is_a_declared_parameter_and_back():
    flat = load_parameter_file(config_path('planner.yaml'))
    assert set(flat) == set(PARAMS.to_flat())
    assert PlannerParams.from_flat(PARAMS.to_flat()) == PARAMS


def test_every_field_is_described():
    for group, kind in GROUPS.items():
        for field in dataclasses.fields(kind):
            meta = describe(f'{group}.{field.name}')
            assert meta['description'], f'{group}.{field.name} has no description'


def test_replace_keeps_the_rest():
    changed = PARAMS.replace(**{'sip.pushing': False})
    assert changed.sip.pushing is False and changed.promp == PARAMS.promp


def test_node_section_overrides_wildcard(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    sip: {cluster_radius: 0.04}\n'
                    'planner_node:\n  ros__parameters:\n    sip: {cluster_radius: 0.06}\n')
    assert load_parameter_file(path)['sip.cluster_radius'] == 0.06
    assert load_parameter_file(path, 'other_node')['sip.cluster_radius'] == 0.04


@pytest.mark.parametrize('text, message', [
    ('[1, 2]', 'does not hold a mapping'),
    ('/**:\n  parameters: {}\n', 'has no ros__parameters'),
    ('/**: [\n', 'cannot read parameter file'),
])
def test_bad_parameter_files(tmp_path, text, message):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ParameterError, match=message):
        load_parameter_file(path)


def test_missing_parameter_named():
    flat = PARAMS.to_flat()
    del flat['arm.link1_length']
    with pytest.raises(ParameterError, match='arm.link1_length is missing'):
        PlannerParams.from_flat(flat)


@pytest.mark.parametrize('name, value', [('arm.position_min', [0.6, 0.0, 0.0]),
                                         ('arm.joint_names', ['a', 'a', 'b']),
                                         ('arm.elbow', 0),
                                         ('promp.n_steps', 5),
                                         ('sip.cluster_radius', -0.05)])
def test_out_of_range(name, value):
    with pytest.raises(ParameterError, match=name.split('.')[0]):
        PARAMS.replace(**{name: value})
