"""The picture people look at: a camera that fits the fleet, visible targets, a time and formation label,
the figures' colours, and a GIF written frame by frame."""

import numpy as np
import pytest

pygame = pytest.importorskip("pygame")
PIL = pytest.importorskip("PIL")

import fleet_env  # noqa: E402
from fleet_env._gif import GifStream  # noqa: E402
from fleet_env.render import COLOURS, VEHICLES  # noqa: E402


def encode(frames, delay_ms: int, colours=()) -> bytes:
    """The GIF of ``frames`` as bytes."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        gif = GifStream(Path(d) / "x.gif", delay_ms, colours)
        for f in frames:
            gif.add(f)
        return gif.close().read_bytes()


def _frame(env):
    return env.render()


def test_the_camera_fits_the_fleet_and_each_target_is_a_visible_marker(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = fleet_env.parallel_env("paper", render_mode="rgb_array")
    env.reset(seed=0)
    frame = _frame(env)
    leader = np.all(frame == VEHICLES[0], axis=-1)
    assert leader.sum() > 400  # the leader's footprint (1.96 x 1.30 m) is well over 20 x 20 px, not ~15 px long
    ppm = env._renderer.ppm
    centre = np.concatenate([env.world.pose[:, :2], env.target_pose[:, :2]]).mean(axis=0)  # the camera's
    for i, tp in enumerate(env.target_pose):  # a white diamond ringed in the follower's colour at each target
        cx, cy = (tp[0] - centre[0]) * ppm + 320, 240 - (tp[1] - centre[1]) * ppm
        patch = frame[int(cy) - 12 : int(cy) + 13, int(cx) - 12 : int(cx) + 13]
        assert np.all(patch == (255, 255, 255), axis=-1).sum() > 10
        assert np.all(patch == VEHICLES[i + 1], axis=-1).sum() > 10
    label = frame[:30, :300]
    assert (label.sum(axis=-1) < 150).sum() > 50  # dark text: the time and the formation


def test_a_fixed_scale_is_kept():
    env = fleet_env.parallel_env("paper", render_mode="rgb_array", render={"pixels_per_meter": 8.0})
    env.reset(seed=0)
    _frame(env)
    assert env._renderer.ppm == 8.0


def test_the_label_names_the_formation_change(monkeypatch):
    from fleet_env.render import Renderer

    env = fleet_env.parallel_env("paper")
    env.reset(seed=0)

    class Plan:
        sfr_target = "line"

    class Leader:
        formation_name, reconfiguring, plan = "triangle", True, Plan()

    monkeypatch.setattr(type(env), "leader", property(lambda self: Leader()))
    assert Renderer._label(env) == "t =    0.0 s   formation: triangle -> line"


def test_gif_frames_round_trip_in_the_palette_and_repeats_lengthen_the_delay():
    from io import BytesIO

    from PIL import Image

    rng = np.random.default_rng(0)
    colours = np.array(COLOURS, dtype=np.uint8)
    frames = [colours[rng.integers(len(colours), size=(12, 16))] for _ in range(3)]
    data = encode([frames[0], frames[1], frames[1], frames[2]], 100, COLOURS)
    with Image.open(BytesIO(data)) as gif:
        assert gif.n_frames == 3
        durations = []
        for k in range(3):
            gif.seek(k)
            np.testing.assert_array_equal(np.asarray(gif.convert("RGB")), frames[k])
            durations.append(gif.info["duration"])
    assert durations == [100, 200, 100]


def test_the_gif_is_written_as_the_frames_come_and_renamed_at_the_end(tmp_path):
    path = tmp_path / "episode.gif"
    path.write_bytes(b"the previous gif")
    stream = GifStream(path, 100, COLOURS)
    sizes = []
    rng = np.random.default_rng(1)
    for _ in range(4):
        stream.add(rng.integers(0, 255, (40, 60, 3), dtype=np.uint8))
        sizes.append(stream._fh.tell())
    assert sizes == sorted(sizes) and sizes[1] > sizes[0] > 0  # each frame reaches the file as it is added
    assert path.read_bytes() == b"the previous gif"  # until close()
    stream.close()
    assert path.read_bytes()[:6] == b"GIF89a" and len(list(tmp_path.iterdir())) == 1
    again = GifStream(path, 100, COLOURS)
    again.add(np.zeros((40, 60, 3), np.uint8))
    again.abort()  # an interrupted demo: the finished GIF stays, no temporary file is left
    assert path.read_bytes()[:6] == b"GIF89a" and len(list(tmp_path.iterdir())) == 1
