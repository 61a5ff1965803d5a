"""realrobot/plant.py: the Plant value and its edits, against plants written out by hand; its check against
the spec's own disturbance models; its YAML, read back to the same value."""

import numpy as np
import pytest

from neuralpd.errors import SpecError
from neuralpd.realrobot.plant import IDEAL, Plant
from neuralpd.spec.load import validate_spec

PLANT = Plant(
    (
        {"kind": "delay", "seconds": [0.02, 0.03, 0.0]},
        {"kind": "actuator", "tau": [0.05, 0.08, 0.0], "gain": [1.0, 0.9, 1.0]},
        {"kind": "saturation", "max_speed": [1.0, 1.0, 1.0]},
    )
)


def test_with_draw_sets_delays_lags_and_gains_and_reads_a_draw_of_lags_only():
    draw = {"delay": [0.01, 0.04, 0.0], "tau": [0.09, 0.05, 0.0], "gain": [1.01, 0.92, 1.0]}
    drawn = PLANT.with_draw(draw).as_list()
    assert drawn[0] == {"kind": "delay", "seconds": draw["delay"]}
    assert drawn[1] == {"kind": "actuator", "tau": draw["tau"], "gain": draw["gain"]}
    assert drawn[2] == PLANT.models[2]
    old = PLANT.with_draw({"tau": draw["tau"], "gain": draw["gain"]}).as_list()  # identify's draws of 0.3
    assert old[0] == PLANT.models[0] and old[1]["tau"] == draw["tau"]
    assert PLANT.with_draw(None) is PLANT
    assert np.isclose(PLANT.models[0]["seconds"][0], 0.02)  # the plant itself untouched


def test_an_edit_never_changes_the_plant_it_was_given():
    models = [{"kind": "delay", "seconds": [0.01, 0.01]}]
    plant = Plant(tuple(models))
    models[0]["seconds"][0] = 9.0  # the caller's list changed after: the plant holds its own copy
    plant.as_list()[0]["seconds"][1] = 9.0  # ... and so is what it hands out
    assert plant.models[0]["seconds"] == [0.01, 0.01]
    later = plant.with_delay(0.02, [1], 2)
    assert later.models[0]["seconds"] == [0.01, 0.03] and plant.models[0]["seconds"] == [0.01, 0.01]


def test_per_joint_values_and_the_models_added_where_there_is_none():
    assert PLANT.per_joint("actuator", "tau", 0.0, 3) == [0.05, 0.08, 0.0]
    assert PLANT.per_joint("stiction", "breakaway", 0.0, 3) == [0.0, 0.0, 0.0]
    assert Plant(({"kind": "floor", "std": [0.1], "tau": 0.2},)).per_joint("floor", "tau", 0.0, 2) == [0.2, 0.2]
    assert IDEAL.with_delay(0.0, range(3), 3) is IDEAL  # nothing to add: not even a model
    assert IDEAL.with_delay(0.005, [0], 3).as_list() == [{"kind": "delay", "seconds": [0.005, 0.0, 0.0]}]
    scaled = PLANT.scale_lags(2.0, 3)
    assert scaled.models[1] == {"kind": "actuator", "tau": [0.1, 0.16, 0.0], "gain": [1.0, 0.9, 1.0]}
    assert IDEAL.scale_lags(2.0, 2).models == ({"kind": "actuator", "tau": [0.0, 0.0], "gain": [1.0, 1.0]},)


def test_a_joint_made_neutral_keeps_the_others():
    neutral = PLANT.neutral_joint(1, [2.0, 3.0, 4.0]).as_list()
    assert neutral[0]["seconds"] == [0.02, 0.0, 0.0]
    assert neutral[1] == {"kind": "actuator", "tau": [0.05, 0.0, 0.0], "gain": [1.0, 1.0, 1.0]}
    assert neutral[2]["max_speed"] == [1.0, 3.0, 1.0]


def test_models_by_kind_the_lever_and_the_base_frame():
    with_lever = PLANT.with_model({"kind": "jacobian_error", "dy_dyaw": 0.033})
    assert with_lever.lever == 0.033 and PLANT.lever == 0.0
    assert with_lever.kinds() == ["delay", "actuator", "saturation", "jacobian_error"]
    moved = with_lever.with_model({"kind": "jacobian_error", "dy_dyaw": 0.01})
    assert moved.kinds() == with_lever.kinds() and moved.lever == 0.01  # in place, not added
    assert with_lever.without("jacobian_error", "delay").kinds() == ["actuator", "saturation"]
    assert PLANT.model("floor") is None and PLANT.model("delay") == PLANT.models[0]


def test_a_plant_reads_back_from_its_yaml():
    assert Plant.from_yaml(PLANT.to_yaml(), "p.yaml") == PLANT
    assert Plant.from_yaml("disturbance: []\n") == IDEAL and not IDEAL and len(PLANT) == 3


@pytest.mark.parametrize(
    "models",
    [
        [{"kind": "delay", "seconds": -1}],
        [{"kind": "actuator", "tua": [0.1]}],
        [{"kind": "wobble"}],
        [{"kind": "delay", "seconds": [0.01]}, {"kind": "floor", "std": "rough"}],
    ],
)
def test_a_plant_the_spec_would_refuse_is_refused_in_the_spec_s_own_lines(models):
    """Plant.checked says what validate_spec says of the same models in a spec, naming the file and field."""
    with pytest.raises(SpecError) as spec:
        validate_spec(
            {"trajectory": {"kind": "circle"}, "controller": {"kind": "pid"}, "disturbance": models}, "p.yaml"
        )
    with pytest.raises(SpecError) as plant:
        Plant.checked(models, "p.yaml")
    assert plant.value.lines == spec.value.lines and plant.value.lines[0].startswith("p.yaml: disturbance.")


@pytest.mark.parametrize(
    "text, line",
    [
        ("disturbance: 3\n", "p.yaml: disturbance: a list of disturbance models"),
        ("[1, 2\n", "p.yaml: not YAML"),
    ],
)
def test_text_that_holds_no_plant_is_one_line(text, line):
    with pytest.raises(SpecError) as caught:
        Plant.from_yaml(text, "p.yaml")
    assert len(caught.value.lines) == 1 and caught.value.lines[0].startswith(line), caught.value.lines
