"""The public API does not trap: names resolve, none hides a submodule, ``import pdav`` is
light, and float64 is on whenever pdav code uses JAX (docs/design.md items 9 and 10)."""

from __future__ import annotations

import ast
import importlib
import importlib.metadata
import pkgutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

import pdav

SRC = Path(pdav.__file__).resolve().parent
HEAVY = ("jax", "jaxlib", "diffrax", "matplotlib", "xarray", "dask", "distributed", "plotly", "scipy")
HEAVY += ("numba",)

#: Known shadows still to be fixed: (package, name); none left (the report's module is
#: pdav/report/build.py, so ``pdav.report.reproduce`` is only the function).
KNOWN_SHADOWS: set[tuple[str, str]] = set()

#: Modules that import JAX but not yet pdav._jax (others are editing them); each entry
#: flips to a failure (strict xfail) once the line is in, so delete it then.
AWAITING_JAX_LINE: set[str] = set()


def _fresh(code: str) -> str:
    """Run ``code`` in a fresh interpreter (nothing imported yet) and return its stdout."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return res.stdout


def _packages() -> list[types.ModuleType]:
    pkgs = [pdav]
    for info in pkgutil.walk_packages(pdav.__path__, "pdav."):
        if info.ispkg:
            pkgs.append(importlib.import_module(info.name))
    return pkgs


def _shadows() -> list[tuple[str, str]]:
    """``(package, name)`` where a name of ``package.__all__`` is not the submodule of the
    same name that the package has."""
    found = []
    for pkg in _packages():
        subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
        for name in getattr(pkg, "__all__", ()):
            if name in subs and not isinstance(getattr(pkg, name), types.ModuleType):
                found.append((pkg.__name__, name))
    return found


def test_every_public_name_resolves():
    assert len(pdav.__all__) == len(set(pdav.__all__))
    for pkg in _packages():
        for name in getattr(pkg, "__all__", ()):
            assert getattr(pkg, name) is not None, f"{pkg.__name__}.{name}"
    assert set(pdav.__all__) <= set(dir(pdav))
    with pytest.raises(AttributeError):
        pdav.no_such_name  # noqa: B018


def test_static_all_matches_the_lazy_tables():
    import pdav.integrate

    assert set(pdav.__all__) == {"__version__", "so3", *pdav._EXPORTS}
    assert set(pdav.integrate.__all__) == set(pdav.integrate._EXPORTS)


def test_the_first_names_a_user_needs_are_exported():
    from pdav.integrate.simulate import SimulationResult, simulate
    from pdav.io.scenario import load_scenario, paper_scenario, scenario_to_dict

    assert pdav.simulate is simulate and pdav.SimulationResult is SimulationResult
    assert pdav.load_scenario is load_scenario and pdav.paper_scenario is paper_scenario
    assert pdav.scenario_to_dict is scenario_to_dict
    assert pdav.load_scenario(None) == pdav.paper_scenario()


def test_no_public_name_shadows_a_submodule():
    bad = [s for s in _shadows() if s not in KNOWN_SHADOWS]
    assert not bad, bad
    # the trap of issue 10: pdav.errors was the function control.errors
    import pdav.errors

    assert isinstance(pdav.errors, types.ModuleType) and issubclass(pdav.errors.PdavError, Exception)
    from pdav.model.control import errors

    assert pdav.error_vectors is errors


def test_known_shadows_are_gone():
    assert not [s for s in _shadows() if s in KNOWN_SHADOWS]


def test_version_has_one_source():
    from pdav._version import __version__

    assert pdav.__version__ == __version__ == importlib.metadata.version("pdav")


def test_pdav_version_command(capsys):
    from pdav.cli import main

    main(["--version"])  # exits 0: main only calls sys.exit on a nonzero code
    assert capsys.readouterr().out.strip() == f"pdav {pdav.__version__}"


def test_import_pdav_and_the_cli_load_nothing_heavy():
    """``import pdav`` (and the CLI, whose --help must answer at once) load no JAX,
    matplotlib, xarray, Dask, plotly, SciPy or Numba: the front is lazy."""
    out = _fresh(
        f"import sys, pdav; a = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}); "
        f"import pdav.cli; b = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}); "
        "print(len(a), len(b), a[:5], b[:5])"
    )
    assert out.startswith("0 0 "), out


def test_x64_is_on_when_pdav_code_uses_jax():
    """A fresh process that imports one JAX-using pdav module (without ``import jax``
    first, without the package front importing anything) computes in float64."""
    out = _fresh(
        "import pdav.model.equilibria as e, pdav.io.scenario as s, jax; "
        "eq = e.equilibrium(s.paper_scenario(), 'antipodal'); "
        "print(jax.config.jax_enable_x64, eq.R.dtype, eq.omega.dtype)"
    )
    assert out.split() == ["True", "float64", "float64"]
    out = _fresh("import pdav.so3 as so3, jax.numpy as jnp; print(so3.hat(jnp.ones(3)).dtype)")
    assert out.strip() == "float64"


def _jax_modules() -> list[str]:
    """Modules (relative to src/pdav) with any import of jax, jaxlib, diffrax or equinox."""
    names = []
    for path in sorted(SRC.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                mods = [node.module or ""]
            if any(m.split(".")[0] in ("jax", "jaxlib", "diffrax", "equinox") for m in mods):
                names.append(path.relative_to(SRC).as_posix())
                break
    return [n for n in names if n != "_jax.py"]


def _jax_line_first(rel: str) -> bool:
    """An ``import pdav._jax`` precedes (in line order) the module's first JAX import; a
    module that imports JAX only inside a function may import the switch there."""
    first_jax, switch = None, None
    for node in ast.walk(ast.parse((SRC / rel).read_text())):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            mods = [node.module or ""]
        else:
            continue
        if "pdav._jax" in mods:
            switch = min(node.lineno, switch or node.lineno)
        if any(m.split(".")[0] in ("jax", "jaxlib", "diffrax", "equinox") for m in mods):
            first_jax = min(node.lineno, first_jax or node.lineno)
    return switch is not None and first_jax is not None and switch < first_jax


def test_jax_modules_are_found():
    mods = _jax_modules()
    assert "so3.py" in mods and "analysis/linear/floquet.py" in mods  # the scan is not vacuous


@pytest.mark.parametrize(
    "rel",
    [
        pytest.param(m, marks=pytest.mark.xfail(strict=True, reason="pdav._jax line not yet added"))
        if m in AWAITING_JAX_LINE
        else m
        for m in _jax_modules()
    ],
)
def test_every_jax_module_imports_the_x64_switch_first(rel):
    assert _jax_line_first(rel), f"src/pdav/{rel}: add `import pdav._jax  # noqa: F401` above `import jax`"


def test_jax_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    from pdav._jax import cache_dir

    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("PDAV_JAX_CACHE", str(tmp_path))
    assert cache_dir() == str(tmp_path)
    monkeypatch.setenv("PDAV_JAX_CACHE", "")
    assert cache_dir() is None  # empty: off
    monkeypatch.delenv("PDAV_JAX_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == str(tmp_path / "pdav" / "jax")
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert cache_dir() is None  # JAX reads its own variable


def test_every_pdav_program_is_compiled_through_its_one_jit():
    """``jax.jit`` appears only in ``pdav/_jax.py``: every other module compiles through
    ``pdav._jax.jit`` (or ``jit_traced_cache``), so all get pdav's XLA options."""
    found, users = [], 0
    for path in sorted(SRC.rglob("*.py")):
        if path.name == "_jax.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            is_jit = isinstance(node, ast.Attribute) and node.attr in ("jit", "filter_jit")
            if is_jit and isinstance(node.value, ast.Name) and node.value.id in ("jax", "eqx", "equinox"):
                found.append(f"{path.relative_to(SRC)}:{node.lineno}")
            if isinstance(node, ast.ImportFrom) and node.module in ("jax", "equinox"):
                if {a.name for a in node.names} & {"jit", "filter_jit"}:
                    found.append(f"{path.relative_to(SRC)}:{node.lineno}")
            if isinstance(node, ast.ImportFrom) and node.module == "pdav._jax":
                users += bool({a.name for a in node.names} & {"jit", "jit_traced_cache"})
    assert not found, f"use pdav._jax.jit instead of jax.jit at {found}"
    assert users >= 12  # the scan is not vacuous: the integrators' and analyses' modules


def test_pdavs_jit_gives_its_xla_options_or_xla_defaults(monkeypatch):
    import pdav._jax as pj

    import jax

    try:
        jax.jit(lambda x: 2.0 * x, compiler_options=dict(pj.CPU_OPTIONS)).lower(1.0).compile()
        known = jax.default_backend() == "cpu"
    except Exception:  # noqa: BLE001  (an XLA without the option)
        known = False
    assert pj.compiler_options() == (dict(pj.CPU_OPTIONS) if known else None)
    # the options reach the top-level jax.jit of a pdav program, and only that one
    seen = []
    real_jit = jax.jit

    def spy(fun, **kwargs):
        seen.append(kwargs.get("compiler_options"))
        return real_jit(fun, **kwargs)

    monkeypatch.setattr(pj.jax, "jit", spy)
    f = pj.jit(lambda x, n: x * n, static_argnames=("n",))
    assert seen == [None]  # the nested form, built at once: no options
    assert float(f(1.5, n=3)) == 4.5 and seen == [None, pj.compiler_options()]
    g = pj.jit(lambda x: f(x, n=2) + 1.0)  # f inside another program: no options there
    assert float(g(1.0)) == 3.0 and seen[-1] == pj.compiler_options()
    monkeypatch.undo()
    # an option this XLA does not have: the probe says so, and programs compile with defaults
    monkeypatch.setattr(pj, "CPU_OPTIONS", {"xla_cpu_no_such_option_in_any_xla": True})
    pj._xla_takes_options.cache_clear()
    try:
        assert pj.compiler_options() is None
        assert float(pj.jit(lambda x: x + 1.0)(2.0)) == 3.0
    finally:
        monkeypatch.undo()
        pj._xla_takes_options.cache_clear()
    assert pj.compiler_options() == (dict(pj.CPU_OPTIONS) if known else None)


def test_the_traced_cache_inside_another_program_takes_closed_over_values(monkeypatch, tmp_path):
    # no tracer among its arguments, yet inside an outer trace: XLA options may not be given
    # there ("compiler_options can only be passed to top-level jax.jit"), so it must not cache
    from pdav._jax import jit, jit_traced_cache

    import jax
    import jax.numpy as jnp

    pytest.importorskip("flatbuffers")
    monkeypatch.setenv("PDAV_JAX_CACHE", str(tmp_path))
    sq = jit_traced_cache(lambda x: x * x)
    c = jnp.arange(3.0)
    out = jax.lax.map(lambda _: sq(c), jnp.zeros(2))  # c closed over, not a tracer
    assert out.tolist() == [[0.0, 1.0, 4.0]] * 2
    assert float(jit(lambda y: sq(jnp.asarray(2.0)) + y)(1.0)) == 5.0


#: Public names that are inputs, not results: the validated parameter sets, and the model's
#: pytrees of arrays that JAX traces (NamedTuples, internal by the result convention).
_INPUTS = {"Plant", "Gains", "Segment", "Reference", "Integrator", "Initial", "Scenario", "Mismatch",
           "FlowSettings", "LoopArrays", "Errors", "ReferenceState", "Equilibrium"}  # fmt: skip


def test_every_public_result_is_a_frozen_dataclass_with_to_dict():
    """The one result convention (docs/design.md item 12): every class pdav exports that is
    not an input or an exception is a frozen dataclass with ``to_dict``."""
    import dataclasses
    import inspect

    results = []
    for name in pdav.__all__:
        obj = getattr(pdav, name)
        if not inspect.isclass(obj) or issubclass(obj, BaseException) or name in _INPUTS:
            continue
        results.append(name)
        assert dataclasses.is_dataclass(obj) and obj.__dataclass_params__.frozen, name
        assert callable(getattr(obj, "to_dict", None)), name
    assert {"SimulationResult", "BatchResult", "EigenStructure", "Floquet", "NutationEstimate"} <= set(
        results
    )


def test_simulation_result_to_dict_and_to_xarray():
    import json

    from pdav.integrate.simulate import simulate
    from pdav.io.scenario import scenario_to_dict
    from pdav.model.params import Integrator, Reference, Scenario, Segment

    sc = Scenario(reference=Reference(hold=0.01, segments=(Segment(angle_deg=5.0, duration=0.02),)),
                  integrator=Integrator(step=1e-5, sample_rate=1000.0))  # fmt: skip
    res = simulate(sc)
    d = json.loads(json.dumps(res.to_dict()))
    assert d["scenario"] == json.loads(json.dumps(scenario_to_dict(sc)))
    assert len(d["t"]) == res.t.size == 31 and d["omega"][-1] == res.omega[-1].tolist()
    assert d["method"] == "rkmk4" and d["steps"] == res.steps and d["orthogonality_error"] < 1e-13
    ds = res.to_xarray()
    assert ds["omega"].attrs["units"] == "rad s-1" and ds["u"].attrs["units"] == "N m"
    assert ds["time"].attrs["units"] == "s" and ds.sizes["time"] == 31
    assert json.loads(ds.attrs["scenario_json"]) == d["scenario"]


def test_jsonable_results_of_the_linear_analyses():
    """``to_dict`` of a NamedTuple-free result: complex numbers as ``[re, im]``, arrays as
    lists, nested results as dicts; the values are those of the object."""
    import json

    import numpy as np

    from pdav.analysis.linear.frequency import nutation_estimate
    from pdav.io.scenario import paper_scenario

    est = nutation_estimate(paper_scenario())
    d = json.loads(json.dumps(est.to_dict()))
    assert d["nutation_hz"] == est.nutation_hz and d["lambda_1"] == [est.lambda_1.real, est.lambda_1.imag]
    lam = np.array([complex(*p) for p in d["eigen"]["eigenvalues"]])
    np.testing.assert_array_equal(lam, est.eigen.eigenvalues)
    assert d["eigen"]["classification"] == est.eigen.classification
