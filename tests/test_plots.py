"""Figures rebuilt from a run folder (epivs_mj.outputs.plots)."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from epivs_mj.config import scenario
from epivs_mj.outputs.plots import PLOT_NAMES, make_plots, read_log
from epivs_mj.run import loop

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished fig5_case3_rotate run (exact sensing, kinematic plant)."""
    out = tmp_path_factory.mktemp("plots_run")
    loop.run(scenario.load(ROOT / "scenarios/paper/fig5_case3_rotate.toml"), out)
    return out


def _check_png(path: Path) -> None:
    """A non-empty PNG that decodes to a reasonably sized image."""
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, path
    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.shape[0] >= 200 and img.shape[1] >= 400, (path, img.shape)
    assert float(np.ptp(img[..., :3])) > 0.0, f"{path} is blank"


def test_make_plots_writes_every_png(run_dir: Path) -> None:
    written = make_plots(run_dir)
    names = sorted(p.name for p in written)
    assert names == sorted(f"{n}.png" for n in PLOT_NAMES)
    for p in written:
        assert p.parent == run_dir / "plots"
        _check_png(p)


def test_rebuild_from_saved_folder(run_dir: Path, tmp_path: Path) -> None:
    first = sorted(p.name for p in make_plots(run_dir))
    copy = tmp_path / "copy"
    copy.mkdir()
    for f in ("log.csv", "timing.csv", "metrics.json", "scenario.toml"):
        shutil.copy(run_dir / f, copy / f)
    again = make_plots(copy)
    assert sorted(p.name for p in again) == first
    for p in again:
        _check_png(p)


def test_svg_and_pdf_on_request(run_dir: Path) -> None:
    written = make_plots(run_dir, formats=("svg", "pdf"))
    assert len(written) == 2 * len(PLOT_NAMES)
    for p in written:
        head = p.read_bytes()[:200]
        if p.suffix == ".pdf":
            assert head.startswith(b"%PDF")
        else:
            assert p.suffix == ".svg" and b"<svg" in p.read_bytes()[:2000]


def test_read_log_nan_and_final_row(run_dir: Path) -> None:
    log = read_log(run_dir / "log.csv")
    assert log["mode"].dtype.kind == "U"
    assert log["mode"][-1] == "final"
    assert log["t"].dtype == float and np.isfinite(log["t"]).all()
    # the final row has no command and no epipoles: empty cells read as NaN
    assert math.isnan(log["v"][-1]) and math.isnan(log["e23"][-1]) and math.isnan(log["step"][-1])
    assert np.isfinite(log["x"][-1])
    assert set(np.unique(log["step"][:-1])) <= {1.0, 2.0}


def test_read_log_small_file(tmp_path: Path) -> None:
    p = tmp_path / "log.csv"
    p.write_text("t,x,mode,e23\n0.0,1.5,decoupling,\n0.1,,final,3.0\n")
    log = read_log(p)
    assert list(log["mode"]) == ["decoupling", "final"]
    assert log["x"][0] == 1.5 and math.isnan(log["x"][1])
    assert math.isnan(log["e23"][0]) and log["e23"][1] == 3.0


def test_plots_robust_to_missing_data(tmp_path: Path) -> None:
    """A log with no epipoles, no step 2 and no timing/metrics files still gives every figure."""
    (tmp_path / "log.csv").write_text(
        "t,x,z,phi,v,w,step,mode,e23\n"
        "0.0,-1.0,-3.0,0.0,0.1,0.0,1,hold,\n"
        "0.1,-1.0,-2.99,0.0,0.1,0.0,1,hold,\n"
        "0.1,-1.0,-2.99,0.0,,,,final,\n"
    )
    written = make_plots(tmp_path)
    assert sorted(p.name for p in written) == sorted(f"{n}.png" for n in PLOT_NAMES)
    for p in written:
        _check_png(p)
