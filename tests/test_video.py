"""``epivs-mj run ... --video``: a browser-playable H.264 MP4, one frame per control period."""

import csv
import json
import math
import signal
from types import SimpleNamespace

import imageio_ffmpeg
import numpy as np
import pytest
from conftest import SCENARIOS

from epivs_mj import cli
from epivs_mj.config.scenario import load
from epivs_mj.geometry import Camera, Pose
from epivs_mj.laws.smc import EpipolarSMC
from epivs_mj.outputs import video as video_module
from epivs_mj.outputs.frame_layout import (
    FRAME_SIZE,
    INSET_H,
    INSET_TITLE_H,
    INSET_W,
    PANEL_H,
    PANEL_W,
    STRIP_H,
)
from epivs_mj.outputs.frame_text import label, line_height, text_width, wrap
from epivs_mj.outputs.record import WriteError
from epivs_mj.outputs.status_strip import STRIP_PAD, STRIP_TEXT_W, strip_lines
from epivs_mj.outputs.top_view import View, draw_inset, fit_view, inset_map, top_px
from epivs_mj.outputs.video import RunVideo, VideoWriter
from epivs_mj.run import loop
from epivs_mj.sensing.reading import Reading

DIRECT = str(SCENARIOS / "paper" / "fig5_case1_direct.toml")  # kinematic plant, exact, 50 Hz
RENDERED = str(SCENARIOS / "rendered" / "lab_direct.toml")  # mujoco plant, rendered, 10 Hz


def probe(path) -> tuple[dict, list[np.ndarray]]:
    """ffmpeg's metadata of the video and every decoded frame (H, W, 3)."""
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(b, np.uint8).reshape(h, w, 3) for b in gen]
    return meta, frames


def periods(out) -> list[dict]:
    """The control-period rows of log.csv (not the final row)."""
    with open(out / "log.csv", newline="") as f:
        return [r for r in csv.DictReader(f) if r["mode"] != "final"]


def assert_playable(out, fps: float) -> list[np.ndarray]:
    video = out / "video.mp4"
    meta, frames = probe(video)
    assert meta["codec"].startswith("h264")
    assert meta["pix_fmt"].startswith("yuv420p")
    assert tuple(meta["size"]) == FRAME_SIZE == (1280, 592)
    assert meta["fps"] == pytest.approx(fps)
    rows = periods(out)
    assert len(frames) >= len(rows) > 0
    assert len(rows) == json.loads((out / "metrics.json").read_text())["steps"]
    data = video.read_bytes()
    assert 0 < data.find(b"moov") < data.find(b"mdat")  # +faststart: plays while it downloads
    assert not list(out.glob("*.part.mp4"))
    return frames


def test_kinematic_run_writes_video_with_the_epipole_where_the_log_says(tmp_path):
    out = tmp_path / "run"
    rc = cli.main(["run", DIRECT, "--out", str(out), "--set", "duration_s=3", "--video",
                   "--video-fps", "25", "--quiet", "--no-plots"])
    assert rc == cli.EXIT_NOT_CONVERGED
    frames = assert_playable(out, fps=25.0)
    assert len(frames) == 151  # 3 s at 50 Hz: t = 0, 0.02, ..., 3.0
    f0 = frames[0].astype(int)
    onboard, top = f0[:PANEL_H, :PANEL_W], f0[:PANEL_H, PANEL_W:]
    assert top.mean() > 200 and onboard.mean() < 80  # light top view, dark "no image" panel
    # The red e23 line at the x of e23(0) (centre-relative) in the onboard panel.
    e23 = float(periods(out)[0]["e23"])
    u = round(e23 + (PANEL_W - 1) / 2.0)
    col = onboard[100:400, u - 1 : u + 2].reshape(-1, 3).mean(axis=0)
    assert col[0] > 150 and col[0] > col[1] + 80 and col[0] > col[2] + 80, col
    assert onboard[100:400, u + 40].mean() < 60  # and nothing beside it


def test_rendered_run_writes_video_and_changes_nothing_of_the_run(tmp_path):
    a, b = tmp_path / "plain", tmp_path / "video"
    args = ["run", RENDERED, "--set", "duration_s=2", "--quiet", "--no-plots"]
    assert cli.main([*args, "--out", str(a)]) == cli.EXIT_NOT_CONVERGED
    assert cli.main([*args, "--out", str(b), "--video"]) == cli.EXIT_NOT_CONVERGED
    assert not (a / "video.mp4").exists()
    frames = assert_playable(b, fps=10.0)  # default: camera.rate_hz, one frame per period
    assert len(frames) == 21
    assert (a / "log.csv").read_bytes() == (b / "log.csv").read_bytes()
    for f in (frames[0], frames[-1]):
        assert f[:PANEL_H, :PANEL_W].std() > 30 and f[:PANEL_H, PANEL_W:].std() > 20  # two images
        # The tracking view's top-down inset: a dark box in the lower right, over the light floor.
        x0, y0 = 2 * PANEL_W - INSET_W - 6, PANEL_H - INSET_H - 6
        inset = f[y0 + 20 : y0 + INSET_H - 4, x0 + 4 : x0 + INSET_W - 4].astype(int)
        floor = f[y0 - 40 : y0 - 10, x0 + 4 : x0 + INSET_W - 4].astype(int)
        assert np.median(inset) < 70 and np.median(floor) > 120, (np.median(inset), np.median(floor))
    strip = frames[-1][PANEL_H:].astype(int)
    assert strip[:, STRIP_PAD + STRIP_TEXT_W + 2 :].max() < 60  # no text past the right margin


def test_sigint_through_the_cli_keeps_a_playable_video(tmp_path, monkeypatch):
    row = loop.Run._row
    calls = []

    def row_then_sigint(self, *a, **kw):
        row(self, *a, **kw)
        calls.append(1)
        if len(calls) == 12:
            signal.raise_signal(signal.SIGINT)  # the cli's handler sets the flag the loop polls

    monkeypatch.setattr(loop.Run, "_row", row_then_sigint)
    out = tmp_path / "run"
    rc = cli.main(["run", DIRECT, "--out", str(out), "--video", "--quiet", "--no-plots"])
    assert rc == 128 + signal.SIGINT
    assert json.loads((out / "metrics.json").read_text())["stop_reason"] == "interrupted"
    assert len(assert_playable(out, fps=50.0)) == 12


def test_a_run_that_fails_keeps_what_it_recorded(tmp_path, monkeypatch):
    law = EpipolarSMC.__call__
    calls = []

    def failing(self, *a):
        calls.append(1)
        if len(calls) > 8:
            raise RuntimeError("boom")
        return law(self, *a)

    monkeypatch.setattr(EpipolarSMC, "__call__", failing)
    out = tmp_path / "run"
    m = loop.run(load(DIRECT, []), out, video=out / "video.mp4")
    assert m["stop_reason"] == "error" and "boom" in m["message"]
    assert len(assert_playable(out, fps=50.0)) == 8


def test_a_run_without_a_period_leaves_no_video(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "video.mp4").write_bytes(b"an older run's video")
    rc = cli.main(["run", DIRECT, "--out", str(out), "--set", "sensing=points", "--set", "start.phi_deg=89",
                   "--set", "controller.search=false",
                   "--video", "--quiet", "--no-plots"])
    assert rc == cli.EXIT_BAD_INPUT  # too_few_features at the start: no control period ran
    assert not (out / "video.mp4").exists() and not list(out.glob("*.mp4"))


def test_the_video_stops_before_it_takes_the_room_the_log_needs(tmp_path, monkeypatch):
    """Below RESERVE_BYTES of free space the writer stops ffmpeg at once and fails as a full disk:
    no file, no part file, one WriteError naming video.mp4 (the log keeps its room)."""
    real, frames = video_module.shutil.disk_usage, []

    def usage(path):
        got = real(path)
        free = got.free if len(frames) < 5 else video_module.RESERVE_BYTES - 1
        return got._replace(free=free)

    monkeypatch.setattr(video_module.shutil, "disk_usage", usage)
    writer = VideoWriter(tmp_path / "video.mp4", 10)
    frame = np.zeros((64, 64, 3), np.uint8)
    for i in range(9):
        writer.add(frame + i)
        frames.append(i)
    assert writer.frames == 5
    assert not list(tmp_path.iterdir())  # the part file is gone at once, not at close
    with pytest.raises(WriteError) as err:
        writer.close()
    assert str(err.value) == f"cannot write {tmp_path / 'video.mp4'}: No space left on device"
    assert writer.close() == 5  # told once


def test_video_fps_must_be_positive(tmp_path, capsys):
    rc = cli.main(["run", DIRECT, "--out", str(tmp_path), "--video", "--video-fps", "0"])
    assert rc == cli.EXIT_BAD_INPUT
    assert "--video-fps" in capsys.readouterr().err


def test_top_view_maps_metres_to_pixels_x_right_z_up():
    view = View(cx=1.0, cz=-2.0, scale=20.0)
    assert tuple(top_px(view, 1.0, -2.0)) == (PANEL_W // 2, PANEL_H // 2)
    assert tuple(top_px(view, 2.0, -2.0)) == (PANEL_W // 2 + 20, PANEL_H // 2)  # +x: right
    assert tuple(top_px(view, 1.0, -1.0)) == (PANEL_W // 2, PANEL_H // 2 - 20)  # +z: up
    pts = np.array([[3.0, -8.0], [0.0, 0.0], [-1.0, -3.0]])
    px = top_px(fit_view(pts), pts[:, 0], pts[:, 1])
    assert np.all(px > 0) and np.all(px < [PANEL_W, PANEL_H])


# --- labels, wrapping, the tracking camera and its inset ---------------------------------------

LONG = ("I2-I3: degenerate: a homography explains the pair; I1-I2: 7 correspondences < 30; "
        "I2-I2ar: degenerate: a homography explains the pair; the current image tracks 12 corners, "
        "fewer than vision.min_corners = 30: the patterns are not in view from /a/very/long/path/"
        "without/any/space/in/it/that/is/wider/than/the/box/itself/0123456789/0123456789/0123456789")


def test_a_label_is_a_dark_box_under_light_text_over_a_bright_image():
    img = np.full((200, 640, 3), 250, np.uint8)
    x0, y0, x1, y1 = label(img, "onboard camera, 654 tracked corners", (6, 6))
    box = img[y0:y1, x0:x1].astype(int)
    assert np.median(box) < 110  # dark box: background 250 blended at 65 % black
    assert box.max() > 200 and (box.mean(axis=2) > 200).sum() > 50  # light text on it
    assert (img[y1 + 2 :] == 250).all() and (img[:, x1 + 2 :] == 250).all()  # nothing else touched
    assert 150 < x1 - x0 < 400 and 15 < y1 - y0 < 40  # one line


def test_a_long_label_wraps_inside_the_image():
    img = np.full((300, 320, 3), 250, np.uint8)
    x0, y0, x1, y1 = label(img, LONG, (6, 6))
    assert x1 <= 320 and y1 - y0 > 5 * line_height(0.5)  # many lines, none past the right edge
    assert (img[:, x1:] == 250).all()


@pytest.mark.parametrize("width", [60, 200, 640, STRIP_TEXT_W])
@pytest.mark.parametrize("scale", [0.4, 0.55])
def test_wrapped_lines_all_fit_the_width_and_keep_the_text(width, scale):
    lines = wrap(LONG, width, scale)
    assert all(text_width(s, scale) <= width for s in lines), [(s, text_width(s, scale)) for s in lines]
    assert "".join(lines).replace(" ", "") == LONG.replace(" ", "")  # nothing lost
    words = LONG.rsplit(" ", 1)[0]  # without the long path: no word is broken
    if width >= 200:
        assert [w for s in wrap(words, width, scale) for w in s.split()] == words.split()


def test_the_strip_shrinks_its_text_rather_than_cut_it(tmp_path):
    lines, scale = strip_lines(["t = 1.00 s    step 1", "pose", "problem: " + LONG, "run ended: " + LONG])
    assert all(text_width(s, scale) <= STRIP_TEXT_W for s in lines)
    assert len(lines) * line_height(scale) <= STRIP_H - 2 * STRIP_PAD and scale >= 0.3
    video = RunVideo(tmp_path / "v.mp4", 10.0, Camera(), Pose(0.8, -2.5, 0.2), object(), object())
    cmd = SimpleNamespace(step=1, mode="hold", v=0.0, w=0.0)
    strip = video._strip(1.0, Pose(0.8, -2.5, 0.2), cmd, Reading(problem=LONG), ending="lost: " + LONG)
    assert strip.shape == (STRIP_H, 2 * PANEL_W, 3)
    assert strip[:, STRIP_PAD + STRIP_TEXT_W + 2 :].max() == 0  # nothing drawn in the right margin
    rows = np.flatnonzero(strip.max(axis=(1, 2)) > 0)
    assert rows.max() < STRIP_H - 2 and rows.max() > STRIP_H // 2  # the text fills it, all inside


def test_the_inset_draws_path_target_and_robot_on_a_dark_box():
    path = np.array([[0.8 - 0.08 * k, -2.5 + 0.25 * k] for k in range(10)])
    size = (INSET_W, INSET_H - INSET_TITLE_H)
    view = fit_view(np.vstack((path, [[0.0, 0.0]])), margin_m=0.3, fill=0.9, size=size)
    inset = inset_map(view, path, Pose(0.8, -2.5, 0.3), Pose(*path[-1], 0.1))
    assert inset.shape == (INSET_H, INSET_W, 3)
    assert inset[:INSET_TITLE_H].max() > 200  # the title
    r, g, b = (inset[INSET_TITLE_H:, :, i].astype(int) for i in range(3))
    assert ((b > 200) & (r < 150)).sum() > 50  # the path (light blue)
    assert ((r > 200) & (g < 150)).sum() > 20  # the target pose (light red)
    assert ((r > 200) & (g > 200) & (b > 200)).sum() > 20  # the robot (white)
    img = np.full((PANEL_H, PANEL_W, 3), 240, np.uint8)
    draw_inset(img, inset, (PANEL_W - INSET_W - 6, PANEL_H - INSET_H - 6))
    corner = img[PANEL_H - INSET_H - 6 :, PANEL_W - INSET_W - 6 :]
    assert np.median(corner) < 90 and (img[: PANEL_H - INSET_H - 8] == 240).all()


def _robot_pixels(world, renderer, camera: str) -> np.ndarray:
    """Mask (H, W) of the pixels of ``camera`` that show a geom of the robot (segmentation)."""
    import mujoco

    m = world.model
    robot = np.flatnonzero(m.body_rootid[m.geom_bodyid] == m.body("p3dx").id)
    renderer.update_scene(world.data, camera=camera)
    seg = renderer.render()
    return (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(seg[..., 0], robot)


def test_the_tracking_camera_follows_the_robot_large_where_the_overview_shows_it_small(render_backend):
    import mujoco

    from epivs_mj.world.physics import World

    world = World()
    assert world.model.cam_mode[world.model.camera("tracking").id] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    renderer = mujoco.Renderer(world.model, PANEL_H, PANEL_W)
    renderer.enable_segmentation_rendering()
    centres = []
    for pose in (Pose(0.8, -2.5, math.radians(10)), Pose(0.0, 0.0, 0.0), Pose(-1.5, -4.0, -0.35),
                 Pose(1.5, -1.2, 1.1)):
        world.set_pose(pose)
        small, big = (_robot_pixels(world, renderer, c) for c in ("overview", "tracking"))
        ys, xs = np.nonzero(big)
        assert big.sum() > 8000 and big.sum() > 10 * small.sum(), (pose, big.sum(), small.sum())
        assert np.ptp(ys) > 100 and np.ptp(xs) > 100  # over 100 px tall and wide (overview: ~30)
        centres.append((xs.mean(), ys.mean()))
    assert np.ptp(np.array(centres), axis=0).max() < 25  # the robot stays where the camera holds it
    renderer.close()
