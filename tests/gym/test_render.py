"""render_mode="rgb_array": frames of the robot's links from forward kinematics, which move with the
joints; Gymnasium's RecordVideo writes a video of 2 s from them; "human" without a display is refused."""

import gymnasium
import numpy as np
import pytest

import neuralpd.gym as ng
from neuralpd.gym.render import SIZE

SPEC = {"duration": 2.0, "trajectory": {"kind": "rose"}, "controller": {"kind": "pid"}}


def test_frames_show_the_robot_where_its_joints_put_it():
    env = gymnasium.make(ng.ENV_ID, spec=SPEC, render_mode="rgb_array", frame_skip=10)
    obs, _ = env.reset(seed=0)
    first = env.render()
    assert first.shape == (SIZE[1], SIZE[0], 3) and first.dtype == np.uint8
    assert np.array_equal(env.render(), first)  # the same pose, the same frame
    env.unwrapped.q[3] += 0.8  # arm_1 turned: the links move
    moved = env.render()
    assert (np.abs(moved.astype(int) - first).sum(axis=2) > 0).mean() > 0.005
    plain = gymnasium.make(ng.ENV_ID, spec=SPEC)
    plain.reset(seed=0)
    assert plain.render() is None  # no render_mode, no frame


@pytest.mark.expensive
def test_record_video_writes_two_seconds_of_an_episode(tmp_path):
    pytest.importorskip("moviepy", reason="the gym extra's moviepy writes RecordVideo's files")
    env = gymnasium.make(ng.ENV_ID, spec=SPEC, render_mode="rgb_array", frame_skip=40)
    assert env.metadata["render_fps"] == pytest.approx(25.0)  # the env-step rate: a video in real time
    folder = tmp_path / "videos"  # one RecordVideo makes (an existing folder gets its overwrite warning)
    env = gymnasium.wrappers.RecordVideo(env, str(folder), episode_trigger=lambda _: True, disable_logger=True)
    obs, _ = env.reset(seed=0)
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(1.5 * obs["e"])
        steps += 1
        if terminated or truncated:
            break
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert steps == 50 and len(videos) == 1 and videos[0].stat().st_size > 10_000
    import imageio.v2 as imageio

    reader = imageio.get_reader(videos[0])
    frames, fps = reader.count_frames(), reader.get_meta_data()["fps"]
    assert fps == pytest.approx(25.0) and frames / fps == pytest.approx(2.0, abs=0.1)  # 50 steps and the reset frame


def test_human_rendering_without_a_display_is_one_clear_refusal(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ValueError, match="no display here"):
        ng.TrackingEnv(SPEC, render_mode="human")
    with pytest.raises(ValueError, match="render_mode='video'"):
        ng.TrackingEnv(SPEC, render_mode="video")
