"""Scenes beyond the coded lab: ``scene = "gallery"`` or a user's room, ``vision.features``, and
the one-line errors of what cannot run there."""

from __future__ import annotations

import pytest
from conftest import RENDERED_TOML, ROOT

from epivs_mj import api
from epivs_mj.config.scenario import ScenarioError, features_of, load

RENDERED = RENDERED_TOML


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(RENDERED)
    return path


def test_auto_features_are_the_codes_where_the_scene_has_them(scenario):
    assert features_of(load(scenario)) == "coded"
    assert features_of(load(scenario, ['scene="route"'])) == "coded"
    assert features_of(load(scenario, ['scene="gallery"'])) == "sift"
    assert features_of(load(scenario, ['vision.features="orb"'])) == "orb"


def test_a_room_path_is_taken_relative_to_the_scenario_file(tmp_path):
    room = ROOT / "tests" / "data" / "minimal_room.xml"
    (tmp_path / "room.xml").write_text(room.read_text().replace(
        'file="minimal_room_texture.png"', f'file="{room.parent / "minimal_room_texture.png"}"'))
    path = tmp_path / "s.toml"
    path.write_text('scene = "room.xml"\n' + RENDERED.replace("z = -2.5", "z = -2.0"))
    scn = api.load(path)
    assert scn.scene == str((tmp_path / "room.xml").resolve())
    assert features_of(scn) == "sift"


@pytest.mark.parametrize("override, words", [
    (['scene="hall"'], "scene: must be one of 'lab', 'route', 'gallery' or the path of an MJCF "
     "room (.xml), got 'hall'"),
    (['scene="nowhere/room.xml"'], "scene: nowhere/room.xml: no such MJCF room file"),
    (['scene="gallery"', 'vision.features="coded"'], "vision.features: 'coded' needs a scene with "
     "coded boards"),
    (['scene="gallery"', 'controller.law="pbvs"'], "controller.law: pbvs measures its pose by PnP "
     "on the coded corners; vision.features = 'sift' has no 3D points"),
    (['scene="gallery"', 'sensing="points"', 'points.cloud="patterns"'], "points.cloud: 'patterns' "
     "are the corners of coded boards; 'gallery' has none"),
    (['vision.features="akaze"'], "vision.features: 'akaze' is not in this OpenCV"),
    (['vision.descriptors="opponent"'], "vision.descriptors: 'opponent' describes generic features"),
])
def test_what_cannot_run_in_a_scene_is_one_line(scenario, override, words):
    from epivs_mj.vision.keypoints import available

    if "akaze" in override[0] and available("akaze"):
        pytest.skip("this OpenCV has AKAZE")
    with pytest.raises(ScenarioError) as err:
        api.load(scenario, override)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_points_sensing_in_the_gallery_takes_the_paper_cloud(scenario):
    from epivs_mj.sensing.factory import point_cloud
    from epivs_mj.sensing.points import paper_points

    scn = api.load(scenario, ['scene="gallery"', 'sensing="points"'])
    assert point_cloud(scn).shape == paper_points().shape


def test_the_gallery_measures_the_epipoles_on_generic_features(scenario):
    """In the gallery (no codes) the rendered sensing matches SIFT features: I1-I3 and I2-I3
    epipoles within 1.5 px of eqs. (3)-(5) at the true poses, 2.7 m from the target."""
    import numpy as np

    from epivs_mj.geometry import TARGET, Pose, epipole
    from epivs_mj.sensing.factory import make_sensing
    from epivs_mj.world.plants import make_plant

    scn = api.load(scenario, ['scene="gallery"', "camera.latency_s=0.0"])
    plant = make_plant(scn)
    sensing = make_sensing(scn, plant, np.random.default_rng(0))
    try:
        c1 = Pose(0.8, -2.5, np.radians(10.0))
        e13, e31 = sensing.start(c1)
        plant.set_command(0.2, 0.05)
        plant.step(50)
        r = sensing.measure(c1)
        c2 = plant.pose()
    finally:
        sensing.close()
        plant.close()
    a = scn.camera.camera.alpha
    assert sensing.front.points == "sift features"
    assert abs(e13 - epipole(c1, TARGET, a)) < 1.5 and abs(e31 - epipole(TARGET, c1, a)) < 1.5
    assert abs(r.e23 - epipole(c2, TARGET, a)) < 1.5 and abs(r.e32 - epipole(TARGET, c2, a)) < 1.5
    assert r.n23 >= 100
