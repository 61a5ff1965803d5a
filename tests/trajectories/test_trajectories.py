"""Each built-in trajectory is reference.md's formula at its paper parameters; csv interpolates."""

import numpy as np
import pytest

from neuralpd.spec.load import validate_spec
from neuralpd.trajectories import registry as trajectories

T = np.array([0.0, 0.7, 2.5, 4.2, 7.5, 13.0, 59.999])
PI = np.pi


def ref(kind, **params):
    spec = validate_spec({"trajectory": {"kind": kind, **params}, "controller": {"kind": "pid"}}, "t")
    return trajectories.reference(T, spec.trajectory)


def test_circle():
    expected = np.column_stack([np.full_like(T, 0.5), 0.05 * np.cos(0.2 * PI * T), 0.45 + 0.05 * np.sin(0.2 * PI * T)])
    np.testing.assert_allclose(ref("circle"), expected, atol=1e-15)


def test_rose():
    r = 0.035 + 0.015 * np.cos(0.6 * PI * T)
    expected = np.column_stack([np.full_like(T, 0.5), r * np.cos(0.2 * PI * T), 0.45 + r * np.sin(0.2 * PI * T)])
    np.testing.assert_allclose(ref("rose"), expected, atol=1e-15)


def test_trapezoid_is_clipped():
    y = 0.1 * T
    z = np.clip(0.45 + 0.08 * np.sin(2 * PI * y), 0.4, 0.5)
    np.testing.assert_allclose(ref("trapezoid"), np.column_stack([np.full_like(T, 0.5), y, z]), atol=1e-15)
    assert ref("trapezoid")[:, 2].max() == 0.5 and ref("trapezoid")[:, 2].min() == 0.4


def test_sinusoid_line_zsine():
    y = 0.1 * T
    np.testing.assert_allclose(
        ref("sinusoid"),
        np.column_stack([0.5 + 0.05 * np.cos(2 * PI * y), y, 0.45 + 0.05 * np.sin(2 * PI * y)]),
        atol=1e-15,
    )
    np.testing.assert_allclose(ref("line"), np.column_stack([np.full_like(T, 0.5), y, np.full_like(T, 0.45)]))
    np.testing.assert_allclose(
        ref("zsine"), np.column_stack([np.full_like(T, 0.5), y, 0.45 + 0.05 * np.sin(2 * PI * y)]), atol=1e-15
    )


def test_parameters_change_the_curve():
    np.testing.assert_allclose(ref("circle", radius=0.1, center=[0.4, 0.1, 0.5])[0], [0.4, 0.2, 0.5])


def test_csv_is_linear_in_time(tmp_path):
    (tmp_path / "ref.csv").write_text("t,x,y,z\n0,0.5,0.0,0.45\n10,0.5,1.0,0.45\n70,0.5,1.0,0.75\n")
    spec = validate_spec(
        {"trajectory": {"kind": "csv", "path": "ref.csv"}, "controller": {"kind": "pid"}}, "t", base_dir=tmp_path
    )
    got = trajectories.reference(np.array([5.0, 10.0, 40.0]), spec.trajectory)
    np.testing.assert_allclose(got, [[0.5, 0.5, 0.45], [0.5, 1.0, 0.45], [0.5, 1.0, 0.6]])


@pytest.mark.parametrize(
    "body,message",
    [
        ("x,y,z,t\n0,0,0,0\n1,0,0,0\n", "header must be t,x,y,z"),
        ("t,x,y,z\n0,0,0,0\n0,0,0,0\n", "times must increase"),
        ("t,x,y,z\n0,0,0\n1,0,0\n", "at least two rows of 4 numbers"),
    ],
)
def test_bad_csv_files(tmp_path, body, message):
    from neuralpd.spec.load import SpecError

    (tmp_path / "ref.csv").write_text(body)
    with pytest.raises(SpecError, match=message):
        validate_spec(
            {"trajectory": {"kind": "csv", "path": "ref.csv"}, "controller": {"kind": "pid"}}, "t", base_dir=tmp_path
        )


def test_metrics_by_hand():
    from neuralpd import metrics

    e = np.array([[0.0, -2e-3, 0.0], [0.0, 5e-4, 0.0], [0.0, 2e-3, 0.0], [4.0, 1e-4, 0.0]])
    s = metrics.summarize(e, 0.5 * np.arange(1, 5))
    assert s["rms"][0] == 2.0 and s["max_abs"][0] == 4.0 and s["iae"][0] == 2.0
    assert s["mad"][0] == 1.5  # about the mean 1: 1, 1, 1, 3
    assert s["medad"][0] == 0.0  # about the median 0: 0, 0, 0, 4
    assert list(s["settle_1mm"]) == [np.inf, 2.0, 0.5]  # y leaves the band last at t = 1.5 s
    irregular = metrics.summarize(e, np.array([0.1, 0.2, 1.2, 1.5]))
    assert irregular["iae"][0] == pytest.approx(4.0 * 0.3, rel=1e-15)  # the last sample holds 0.3 s
