"""The rendered vision pipeline against the projected truth: corner identity, tracking, epipoles."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest

from epivs_mj.config import scenario
from epivs_mj.geometry import TARGET, Camera, Pose, epipole
from epivs_mj.vision.fundamental import pair_epipoles
from epivs_mj.world import patterns

cv2 = pytest.importorskip("cv2")
from epivs_mj.vision import tracker  # noqa: E402
from epivs_mj.vision.detection import centred  # noqa: E402
from epivs_mj.vision.identification import detect_identified  # noqa: E402
from epivs_mj.vision.neighbours import Tree  # noqa: E402
from epivs_mj.vision.params import VisionParams  # noqa: E402
from epivs_mj.vision.tracker import Tracker  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CAM = Camera()


@pytest.fixture(scope="module")
def plant(render_backend):
    from epivs_mj.world.plant_mujoco import MujocoPlant

    p = MujocoPlant(CAM)
    yield p
    p.close()


def workspace_poses() -> list[Pose]:
    """Starts across the workspace 0.25 <= |x| <= 1.5, z in [-4, -1.2], 0 and +-20 deg off the
    bearing to the target."""
    out = []
    for x in (-1.5, -0.8, -0.25, 0.25, 0.8, 1.5):
        for z in (-4.0, -2.5, -1.2):
            bearing = -math.atan2(-x, -z)
            out += [Pose(x, z, bearing + math.radians(d)) for d in (-20.0, 0.0, 20.0)]
    return out


def observe(plant, pose: Pose) -> tuple[Pose, dict[int, np.ndarray], np.ndarray]:
    """True pose, identified corners {id: centre-relative (2,)} and the image at ``pose``."""
    plant.reset(pose)
    img = plant.render()
    det = detect_identified(img)
    return plant.pose(), {k: centred(v[None], CAM.width, CAM.height)[0]
                          for k, v in det.items()}, img


def pair_errors(a: tuple, b: tuple, method: str = "magsac") -> tuple[float, float] | None:
    """|e_ab - truth|, |e_ba - truth| (px) of one rendered pair, None if F is invalid."""
    (pa, oa, _), (pb, ob, _) = a, b
    ks = sorted(oa.keys() & ob.keys())
    est = pair_epipoles(np.array([oa[k] for k in ks]), np.array([ob[k] for k in ks]), method)
    if not est.valid:
        return None
    return abs(est.e_ab - epipole(pa, pb, CAM.alpha)), abs(est.e_ba - epipole(pb, pa, CAM.alpha))


def test_identification_matches_projected_truth(plant):
    truth_all = patterns.pattern_corners()
    good = total = 0
    for pose in workspace_poses()[::2] + [TARGET]:
        p, obs, _ = observe(plant, pose)
        uv, _ = CAM.project(p, truth_all)
        vis = patterns.visible_corners(CAM, p, margin_px=3.0)
        ids = np.array(list(obs))
        err = np.linalg.norm(np.array([obs[k] for k in ids]) - uv[ids], axis=1)
        good += int((err <= 1.0).sum())
        total += len(ids)
        assert len(ids) >= 0.9 * vis.sum(), (pose, len(ids), int(vis.sum()))
    print(f"identified corners within 1 px of the truth: {good}/{total}")
    assert good / total > 0.99


def test_subpixel_accuracy(plant):
    p, obs, _ = observe(plant, Pose(0.8, -2.5, math.radians(10.0)))
    ids = np.array(list(obs))
    uv, _ = CAM.project(p, patterns.pattern_corners()[ids])
    err = np.linalg.norm(np.array([obs[k] for k in ids]) - uv, axis=1)
    print(f"corner error median {np.median(err):.3f} px, p95 {np.percentile(err, 95):.3f} px")
    assert np.median(err) < 0.15 and np.percentile(err, 95) < 0.3


def test_e12_e21_long_baseline(plant):
    """e12, e21 between two workspace poses >= 1 m apart, against eqs. (3)-(5) at the true poses.

    Measured: median 0.21 px, p95 1.60 px (MAGSAC++, Sampson refinement)."""
    errs, invalid = [], 0
    poses = workspace_poses()
    for pose in poses:
        r = math.hypot(pose.x, pose.z)
        other = Pose(pose.x * (1 - 1.2 / r) + 0.2, pose.z * (1 - 1.2 / r), 0.5 * pose.phi)
        e = pair_errors(observe(plant, pose), observe(plant, other))
        if e is None:
            invalid += 1
            continue
        errs += e
    assert invalid <= 0.1 * len(poses), invalid  # extreme headings see a single board
    errs = np.array(errs)
    print(f"e12/e21: median {np.median(errs):.2f} px, p95 {np.percentile(errs, 95):.2f} px")
    assert np.median(errs) <= 1.5 and np.percentile(errs, 95) <= 5.0


def test_e23_e32_against_target(plant):
    """e23, e32 of workspace poses against the target image, vs eqs. (3)-(5) at the true poses.

    Measured: median 0.07 px, p95 0.58 px over 52 valid pairs; the two poses at (+-1.5, -1.2)
    looking 20 deg beyond the bearing (71 deg off the target's axis) see only a wing, which the
    target image does not: their pair is flagged invalid."""
    i3 = observe(plant, TARGET)
    errs, invalid = [], []
    for pose in workspace_poses():
        e = pair_errors(observe(plant, pose), i3)
        if e is None:
            invalid.append(pose)
            continue
        errs += e
    assert len(invalid) <= 2 and all(abs(p.x) == 1.5 and p.z == -1.2 for p in invalid), invalid
    errs = np.array(errs)
    print(f"e23/e32: median {np.median(errs):.2f} px, p95 {np.percentile(errs, 95):.2f} px")
    assert np.median(errs) <= 1.5 and np.percentile(errs, 95) <= 5.0


def test_tracking_keeps_corners_along_motion(plant):
    plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
    tr = Tracker()
    tr.start(plant.render())
    counts = []
    for k in range(30):  # 3 s at 10 Hz, driving and turning
        plant.set_command(0.3, 0.25 if k < 15 else -0.25)
        plant.step(50)
        tr.update(plant.render())
        counts.append(len(tr))
        p = plant.pose()
        uv, _ = CAM.project(p, patterns.pattern_corners()[tr.ids])
        err = np.linalg.norm(centred(tr.pts, CAM.width, CAM.height) - uv, axis=1)
        # ~0.3 px: the rendered frame and plant.pose() differ by about one physics step of
        # rotation while turning (reported); a few slipped tracks (one square off) remain.
        assert np.mean(err <= 1.0) > 0.97
    print(f"tracked corners min {min(counts)}, fb drops {tr.dropped_fb}, slips {tr.dropped_id}, "
          f"re-found {tr.added}")
    assert min(counts) >= 200


def _rendered_scn(**kw) -> scenario.Scenario:
    return scenario.from_dict({"sensing": "rendered", "plant": "mujoco", **kw})


def test_start_without_patterns_raises_too_few_features(plant):
    from epivs_mj.sensing.reading import SensingFailure
    from epivs_mj.sensing.rendered import RenderedSensing

    s = RenderedSensing(_rendered_scn(), plant, np.random.default_rng(0))
    with pytest.raises(SensingFailure) as exc:
        s.start(Pose(0.5, -2.0, math.pi))  # looking away from every board
    assert exc.value.reason == "too_few_features"


def test_start_leaves_plant_as_fresh_reset(plant):
    from epivs_mj.sensing.reading import SensingFailure
    from epivs_mj.sensing.rendered import RenderedSensing

    c1 = Pose(0.8, -2.5, math.radians(10.0))
    s = RenderedSensing(_rendered_scn(), plant, np.random.default_rng(0))
    try:
        s.start(c1)
    except SensingFailure:
        pass  # whatever the start decides, the plant must be as after a fresh reset
    q, d = plant.world.data.qpos.copy(), plant.world.data.qvel.copy()
    plant.reset(c1)
    np.testing.assert_array_equal(q, plant.world.data.qpos)
    np.testing.assert_array_equal(d, plant.world.data.qvel)


def test_same_images_same_numbers(plant):
    """Determinism: the pipeline gives identical corners and epipoles on identical frames."""
    a, b = (observe(plant, Pose(0.8, -2.5, math.radians(10.0))) for _ in range(2))
    assert a[1].keys() == b[1].keys()
    assert all(np.array_equal(a[1][k], b[1][k]) for k in a[1])
    o = observe(plant, Pose(0.2, -1.2, 0.0))
    assert pair_errors(a, o) == pair_errors(b, o)


def test_rendered_closed_loop_converges(tmp_path):
    from epivs_mj.run.loop import run

    t0 = time.perf_counter()
    m = run(scenario.load(ROOT / "scenarios/rendered/lab_direct.toml"), tmp_path)
    print(f"lab_direct: {m['stop_reason']} in {time.perf_counter() - t0:.1f} s wall")
    assert m["stop_reason"] == "converged", m["message"]
    assert m["final_error"]["position_m"] <= 0.03
    assert m["final_error"]["heading_deg"] <= 1.0


def test_tracker_keeps_its_tracks_when_detection_finds_nothing(plant, monkeypatch):
    """Re-detection that finds no corner (glare, blur) never raises and drops no good track."""
    plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
    img = plant.render()
    tr = Tracker(VisionParams(redetect_every=1))
    tr.start(img)
    before = set(tr.ids.tolist())

    def nothing(g, prm=None):
        return np.empty((0, 2), np.float32)

    # both detections the Tracker calls (start: detect_corners; re-detection: detect_raw)
    monkeypatch.setattr(tracker, "detect_corners", nothing)
    monkeypatch.setattr(tracker, "detect_raw", nothing)
    tr.update(img)
    # every track stays
    assert before <= set(tr.ids.tolist()) and len(before) > 200


def test_backward_pass_only_on_tracks_that_fail_verification(plant, monkeypatch):
    """The forward-backward check runs on the doubtful tracks only; two tracks whose ids are
    swapped (each on the other's corner, no motion: a perfect forward-backward error) still fail
    verification, are dropped, and come back under their own ids in the next frame."""
    plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
    img = plant.render()
    tr = Tracker(VisionParams(redetect_every=1))
    tr.start(img)
    truth = tr.positions()
    a, b = 0, len(tr) // 2
    swapped = [int(tr.ids[a]), int(tr.ids[b])]
    tr.ids[[a, b]] = tr.ids[[b, a]]
    backward = []
    lk = Tracker._lk

    def counted(self, g, p0, back=False, guess=None):
        if back:
            backward.append(len(p0))
        return lk(self, g, p0, back, guess)

    monkeypatch.setattr(Tracker, "_lk", counted)
    tr.update(img)
    assert 2 <= sum(backward) < 0.1 * len(tr)
    assert not set(swapped) & set(tr.ids.tolist())
    tr.update(img)
    got = tr.positions()
    assert set(truth) <= set(got)
    assert max(np.hypot(*(got[i] - truth[i])) for i in truth) < 0.05


def test_redetection_every_third_frame_and_at_once_after_a_loss(plant, monkeypatch):
    """By default the frames between re-detections (every 3rd) are tracked only; a frame whose
    tracking drops more than ``redetect_lost`` tracks is re-detected at once, and its lost corners
    come back."""
    plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
    img = plant.render()
    tr = Tracker()
    tr.start(img)
    checks = []
    check = Tracker._check

    def counted(self, *args, **kwargs):
        checks.append(self._frame)
        return check(self, *args, **kwargs)

    monkeypatch.setattr(Tracker, "_check", counted)
    for _ in range(4):
        tr.update(img)
    assert checks == [3]
    ids = set(tr.ids.tolist())
    tr.pts[:10] = -100.0  # ten tracks lost out of the image
    tr.update(img)
    assert checks == [3, 5]
    assert set(tr.ids.tolist()) == ids


def test_tree_answers_as_a_brute_force_search():
    rng = np.random.default_rng(3)
    p = rng.uniform(0, 640, (300, 2))
    p[10] = p[11] + 0.5  # two points on one corner
    q = rng.uniform(0, 640, (50, 2))
    tree = Tree(p)
    d_all = np.linalg.norm(q[:, None] - p[None], axis=2)
    d, j = tree.query(q, k=3)
    assert np.allclose(d, np.sort(d_all, axis=1)[:, :3]) and (j == np.argsort(d_all, axis=1)[:, :3]).all()
    d, j = tree.query(q, k=1, distance_upper_bound=8.0)
    far = d_all.min(axis=1) >= 8.0
    assert np.isinf(d[far]).all() and (j[far] == len(p)).all() and np.isfinite(d[~far]).all()
    d_pp = np.linalg.norm(p[:, None] - p[None], axis=2)
    want = {(a, b) for a, b in zip(*np.nonzero(d_pp <= 3.0), strict=True) if a < b}
    assert {tuple(x) for x in tree.pairs(3.0)} == want and (10, 11) in want


def test_the_forward_lk_criteria_are_the_scenarios_and_the_backward_pass_keeps_its_own(plant,
                                                                                       monkeypatch):
    """vision.lk_iterations and vision.lk_eps_px reach the forward Lucas-Kanade pass; the
    forward-backward check keeps 30 iterations at 0.01 px."""
    import cv2

    from epivs_mj.sensing.rendered import params_of

    prm = params_of(scenario.load(Path(__file__).parent.parent / "scenarios" / "rendered" /
                                  "lab_direct.toml", ["vision.lk_iterations=7", "vision.lk_eps_px=0.2",
                                                      "vision.lk_predict=false"]))
    assert (prm.lk_iterations, prm.lk_eps_px, prm.lk_predict) == (7, 0.2, False)
    assert VisionParams().lk_predict
    assert (VisionParams().lk_iterations, VisionParams().lk_eps_px) == (30, 0.01)
    seen = []
    lk = cv2.calcOpticalFlowPyrLK

    def spy(*args, **kwargs):
        seen.append(kwargs["criteria"][1:])
        return lk(*args, **kwargs)

    monkeypatch.setattr(cv2, "calcOpticalFlowPyrLK", spy)
    plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
    tr = Tracker(prm)
    tr.start(plant.render())
    tr._lk(tr._gray, tr.pts)
    tr._lk(tr._gray, tr.pts, back=True)
    assert seen == [(7, 0.2), (30, 0.01)]


def test_a_fast_turn_is_followed_from_each_tracks_last_displacement(plant):
    """vision.lk_predict: at 0.4 rad/s on the spot (about 25 px of flow a frame at 10 Hz), the
    forward pass that starts at each track's last displacement slips far fewer tracks onto a
    neighbouring square than one that starts at the track's position, and keeps them on their
    projected corners; the displacement it keeps is the turn's (a camera on the rotation axis:
    about alpha dphi, the same for every corner near the centre)."""
    runs = {}
    for predict in (True, False):
        plant.reset(Pose(0.8, -2.5, math.radians(10.0)))
        tr = Tracker(VisionParams(lk_predict=predict))
        tr.start(plant.render())
        on_corner = []
        for _ in range(6):
            phi = plant.pose().phi
            plant.set_command(0.0, 0.4)
            plant.step(50)
            tr.update(plant.render())
            p = plant.pose()
            uv, _ = CAM.project(p, patterns.pattern_corners()[tr.ids])
            err = np.linalg.norm(centred(tr.pts, CAM.width, CAM.height) - uv, axis=1)
            on_corner.append(np.mean(err <= 1.0))
        runs[predict] = tr, min(on_corner), p.phi - phi
    (pred, pred_ok, dphi), (plain, plain_ok, _) = runs[True], runs[False]
    print(f"slipped: {pred.dropped_id} predicted, {plain.dropped_id} not; on their corners: "
          f"{pred_ok:.3f}, {plain_ok:.3f}")
    assert pred.dropped_id < 0.5 * plain.dropped_id
    assert pred_ok >= 0.99 and len(pred) >= 500
    near = np.linalg.norm(centred(pred.pts, CAM.width, CAM.height), axis=1) < 100.0
    assert np.median(pred.flow[near, 0]) == pytest.approx(CAM.alpha * dphi, abs=1.5)


def test_two_views_2_cm_apart_have_no_parallax_at_the_auto_floor(plant):
    """vision.no_parallax_px = auto: max(0.5, 2.5 camera.noise_px). Two noise-free rendered views
    2 cm apart and turned 10 deg leave about 0.47 px of homography residual: a pair without
    parallax at the auto floor, a pair with epipoles at the old 0.25 px."""
    from epivs_mj.sensing.rendered import no_parallax_px
    from epivs_mj.vision.fundamental import NO_PARALLAX

    assert no_parallax_px(_rendered_scn()) == 0.5
    assert no_parallax_px(_rendered_scn(camera={"noise_px": 0.5})) == 1.25
    assert no_parallax_px(_rendered_scn(vision={"no_parallax_px": 0.25})) == 0.25
    a = observe(plant, Pose(0.8, -2.5, math.radians(10.0)))
    b = observe(plant, Pose(0.82, -2.5, math.radians(20.0)))
    ks = sorted(a[1].keys() & b[1].keys())
    pa, pb = np.array([a[1][k] for k in ks]), np.array([b[1][k] for k in ks])
    assert pair_epipoles(pa, pb, "magsac", planar_px=no_parallax_px(_rendered_scn())).reason == \
        NO_PARALLAX
    assert pair_epipoles(pa, pb, "magsac", planar_px=0.25).valid
