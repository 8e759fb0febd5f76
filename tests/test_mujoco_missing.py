"""Without the optional MuJoCo, its commands say how to install it (issue 22)."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize("args", [("crosscheck", "--engine", "mujoco")])
def test_cli_without_mujoco_says_how_to_install(args):
    # the import of mujoco fails as where it is not installed
    code = "import sys; sys.modules['mujoco'] = None; from pdav.cli import main; main()"
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and 'pip install "pdav[mujoco]"' in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_the_export_needs_no_mujoco(tmp_path):
    code = "import sys; sys.modules['mujoco'] = None; from pdav.cli import main; main()"
    out = tmp_path / "m"
    r = subprocess.run(
        [sys.executable, "-c", code, "export", "mjcf", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert "<inertial" in (out / "plant.xml").read_text()
