import ast
import os
import subprocess
import sys

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

import pdav._jax  # noqa: E402,F401  (float64 before any test builds arrays; `import pdav` is lazy)

from hypothesis import settings  # noqa: E402

# JAX compiles on a function's first call; wall-clock deadlines would measure that, not the test
settings.register_profile("pdav", deadline=None, max_examples=40)
settings.load_profile("pdav")


@pytest.fixture(scope="session")
def fresh_imports():
    """``run(code, roots) -> (stdout, loaded)``: ``code`` in a fresh interpreter, and which of
    the top-level packages ``roots`` it had imported when it ended (sorted)."""

    def run(code: str, roots: tuple[str, ...]) -> tuple[str, list[str]]:
        loaded = f"sorted({{m.split('.')[0] for m in sys.modules}} & {set(roots)!r})"
        probe = f"\nimport sys\nprint({loaded}, file=sys.stderr)"
        res = subprocess.run(
            [sys.executable, "-c", code + probe], capture_output=True, text=True, timeout=600
        )
        assert res.returncode == 0, res.stderr[-2000:]
        return res.stdout, ast.literal_eval(res.stderr.strip().splitlines()[-1])

    return run
