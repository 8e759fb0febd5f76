"""The package type-checks clean, and the backends are visible to the type checker.

A backend is built at run time (:func:`pdav._rebind.build_backend`), so on its own a type
checker sees none of its functions; ``pdav/_backend_types.py`` declares them, generated
from the sources by ``tools/backend_types.py``. These tests run mypy with the project's
configuration (``[tool.mypy]`` in ``pyproject.toml``).
"""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("backend_types", ROOT / "tools" / "backend_types.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def mypy_run(tmp_path_factory):
    """``run(*args) -> CompletedProcess``: mypy from the repository root, one cache for the module."""
    pytest.importorskip("mypy", reason="mypy is in the test extra: pip install '.[test]'")
    cache = tmp_path_factory.mktemp("mypy_cache")

    def run(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-m", "mypy", "--cache-dir", str(cache), *args],
            cwd=ROOT, capture_output=True, text=True, timeout=600, env={**os.environ, **(env or {})},
        )  # fmt: skip

    return run


def test_the_backend_protocols_are_generated_from_the_sources():
    """``_backend_types.py`` is what the generator writes for the sources as they are: a
    function added to a source (or renamed, or given another parameter) must be regenerated."""
    gen = _generator()
    assert (ROOT / "src" / "pdav" / "_backend_types.py").read_text() == gen.render(), (
        "stale: run python tools/backend_types.py"
    )
    from pdav._backend_types import ModelBackend
    from pdav.model import equations

    declared = {n for n in vars(ModelBackend) if not n.startswith("_")}
    assert declared == set(equations.__all__)


def test_mypy_is_clean_over_the_package(mypy_run):
    res = mypy_run()  # files, settings: pyproject.toml
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "Success: no issues found" in res.stdout


def test_a_misspelled_backend_function_fails_the_type_check(mypy_run, tmp_path):
    """The point of the protocols: without them each of these lines passes mypy."""
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from pdav.model.backends import jax_backend, numba_backend\n"
        "from pdav.integrate.compiled import batch_kernels\n"
        "numba_backend().plant_omega_dot(1.0, 2.0, 3.0, 4.0)\n"  # line 3: right
        "numba_backend().plant_omegadot(1.0, 2.0, 3.0, 4.0)\n"  # line 4: misspelled
        "jax_backend().plant_omega_dot(1.0, 2.0, 3.0)\n"  # line 5: an argument short
        "batch_kernels().batch_runn\n"  # line 6: misspelled, another source's backend
    )
    res = mypy_run(str(probe), env={"MYPYPATH": str(ROOT / "src")})
    lines = sorted({int(m) for m in re.findall(r"probe\.py:(\d+): error", res.stdout)})
    assert lines == [4, 5, 6], res.stdout[-3000:]
