"""Shipped data: models/ and scenarios/ in the wheel, scenarios by name, ``scenarios``, ``--version``."""

import fnmatch
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest
from conftest import ROOT

from epivs_mj import __version__
from epivs_mj.config import shipped
from epivs_mj.config.scenario import ScenarioError, check_runnable, load

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_every_shipped_scenario_loads_and_names_resolve():
    entries = shipped.catalog()
    names = {e.name for e in entries if e.kind == "scenario"}
    assert {"rendered/lab_direct", "paper/fig8_noise", "lab/exact_mujoco"} <= names
    assert {e.name for e in entries if e.kind == "sweep"} >= {"studies/noise", "studies/start_map"}
    for e in entries:
        assert e.description, e.name
        if e.kind == "scenario":
            check_runnable(load(shipped.resolve(e.name)), e.name)
    assert shipped.resolve("lab_direct") == shipped.scenarios_dir() / "rendered" / "lab_direct.toml"
    assert shipped.resolve("paper/fig8_noise.toml").name == "fig8_noise.toml"
    # paper/fig7_focal is a scenario, studies/fig7_focal a sweep of the same file name.
    assert shipped.resolve("fig7_focal").parent.name == "paper"
    assert shipped.resolve("fig7_focal", "sweep").parent.name == "studies"


def test_a_file_path_wins_and_unknown_or_ambiguous_names_are_one_line(tmp_path, monkeypatch):
    own = tmp_path / "lab_direct.toml"
    own.write_text('name = "mine"\n')
    monkeypatch.chdir(tmp_path)
    assert shipped.resolve("lab_direct.toml") == Path("lab_direct.toml")
    with pytest.raises(ScenarioError, match="nor a shipped scenario"):
        shipped.resolve("no_such_scenario")
    for sub in ("a", "b"):
        (tmp_path / "s" / sub).mkdir(parents=True)
        (tmp_path / "s" / sub / "twin.toml").write_text('description = "x"\n')
    monkeypatch.setattr(shipped, "scenarios_dir", lambda: tmp_path / "s")
    with pytest.raises(ScenarioError, match=r"more than one .* \(a/twin, b/twin\)"):
        shipped.resolve("twin")
    assert shipped.resolve("b/twin") == tmp_path / "s" / "b" / "twin.toml"


def test_data_dir_prefers_the_copy_inside_an_installed_package(tmp_path, monkeypatch):
    pkg = tmp_path / "site" / "epivs_mj"
    (pkg / "models").mkdir(parents=True)
    monkeypatch.setattr(shipped, "_PACKAGE", pkg)
    assert shipped.data_dir("models") == pkg / "models"
    assert shipped.data_dir("scenarios") == tmp_path / "site" / "scenarios"  # a checkout's layout


def test_the_wheel_config_packs_every_tracked_model_and_scenario_file():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    files = subprocess.run(["git", "ls-files", "models", "scenarios"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    if not files:
        pytest.skip("not a git checkout")
    for f in files:
        top, rest = f.split("/", 1)
        pkg = f"epivs_mj.{top}"
        assert cfg["package-dir"][pkg] == top
        folder = ".".join(["epivs_mj", *Path(f).parent.parts])
        assert folder in cfg["packages"], f"{folder} is missing from [tool.setuptools] packages"
        if f.endswith(".py"):
            continue  # a module of a listed package
        pats = cfg["package-data"][pkg]
        assert any(fnmatch.fnmatch(rest, p) or fnmatch.fnmatch(rest, p.removeprefix("**/"))
                   for p in pats), f"{f} is not in the wheel: add a pattern to package-data"


def test_the_wheel_config_lists_every_python_package():
    """Each folder of epivs_mj/ with an __init__.py is a package the wheel must carry (the law
    modules once went missing from it: an installed epivs-mj failed on import)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for init in (ROOT / "epivs_mj").rglob("__init__.py"):
        pkg = ".".join(init.parent.relative_to(ROOT).parts)
        assert pkg in cfg["packages"], f"{pkg} is missing from [tool.setuptools] packages"


def test_scenarios_command_and_version(cli):
    r = cli("scenarios")
    assert r.returncode == 0 and "rendered/lab_direct" in r.stdout and "studies/noise" in r.stdout
    assert "direct lab start" in r.stdout
    r = cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"epivs-mj {__version__}"


def test_scenarios_without_data_is_one_line(tmp_path, monkeypatch, capsys):
    from epivs_mj import cli as climod

    monkeypatch.setattr(shipped, "scenarios_dir", lambda: tmp_path / "nothing")
    assert climod.main(["scenarios"]) == 2
    assert capsys.readouterr().err.strip().endswith("no shipped scenarios in " + str(tmp_path / "nothing"))


def test_run_by_name(cli, tmp_path):
    r = cli("run", "fig5_case1_direct", "--out", str(tmp_path / "r"), "--no-plots", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r" / "metrics.json").is_file()
    r = cli("check", "no_such_scenario")
    assert r.returncode == 2 and r.stderr.count("\n") == 1


@pytest.mark.slow
def test_wheel_installs_and_runs_from_an_empty_folder(tmp_path):
    """Build the wheel from a clean clone (HEAD), install it apart from the checkout, run elsewhere."""
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"),
                    str(clone)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "dist").glob("epivs_mj-*.whl")
    # A venv that sees this interpreter's packages (the dependencies) but not the checkout.
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=False)
    site = subprocess.run([sys.executable, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    py = env_dir / "bin" / "python"
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                    str(wheel)], check=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {**os.environ, "PYTHONPATH": f"{target}{os.pathsep}{site}", "MUJOCO_GL": "egl"}
    env.pop("EPIVS_MJ_MODELS", None)

    def epivs(*args):
        return subprocess.run([str(py), "-m", "epivs_mj", *args], cwd=empty, env=env, capture_output=True,
                              text=True, timeout=600)

    where = subprocess.run([str(py), "-c",
                            "import epivs_mj.world.physics as w; print(w.__file__, w.models_dir())"],
                           cwd=empty, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert where[0].startswith(str(target)) and where[1] == str(target / "epivs_mj" / "models")
    r = epivs("scenarios")
    assert r.returncode == 0 and "lab_direct" in r.stdout, r.stderr
    r = epivs("--version")
    assert r.stdout.strip() == f"epivs-mj {__version__}"
    r = epivs("run", "lab_direct", "--out", "r", "--no-plots", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (empty / "r" / "metrics.json").is_file()
