"""A plain (not editable) install runs the default cycle from any folder: trees, weights, the robot config,
the default scene and the console's page are package data.

The project is built into a wheel and installed without -e into a fresh virtual environment; its
dependencies are lent from the test's own environment (so nothing is downloaded), and the command runs
from an empty folder; the tree it reports having loaded is the installed one.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_a_wheel_installed_elsewhere_runs_a_grasp_cycle_from_any_folder(tmp_path):
    dist, env_dir, elsewhere = tmp_path / "dist", tmp_path / "fresh", tmp_path / "elsewhere"
    elsewhere.mkdir()
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist),
                    str(REPO)], check=True, capture_output=True, timeout=300)
    (wheel,) = dist.glob("grasp_executive-*.whl")
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    # The dependencies, after the fresh site-packages (their .pth files run too: pin's put pinocchio on the
    # path). The checkout's editable install is among them; the assertions below show it is not what runs.
    lent = sysconfig.get_paths()["purelib"]
    (site / "zz_lent_dependencies.pth").write_text(f"import site; site.addsitedir({lent!r})\n")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
    executive = [str(python), "-c", "import sys; from executive.cli import main; sys.exit(main())"]

    shown = subprocess.run([*executive, "show"], cwd=elsewhere, capture_output=True, text=True, timeout=120, env=env)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.splitlines()[0] == f"{site / 'trees' / 'grasp_cycle.xml'}: valid"  # the installed tree

    done = subprocess.run([*executive, "run", "--camera-size", "320", "240"], input="grasp banana\nquit\n",
                          cwd=elsewhere, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    (result,) = [e for e in map(json.loads, done.stdout.splitlines()) if e["event"] == "result"]
    assert result["success"], result
    assert not list(elsewhere.iterdir())  # nothing written where it ran
    page = site / "executive" / "console_page"
    assert {p.name for p in page.iterdir()} == {"index.html", "console.js", "console.css"}  # the console, offline
    imported = subprocess.run([str(python), "-c", "import executive, perception; print(executive.__file__, perception.__file__)"],
                              cwd=elsewhere, capture_output=True, text=True, env=env, check=True).stdout.split()
    assert all(path.startswith(str(site)) for path in imported), imported
