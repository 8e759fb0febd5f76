"""Fuzzing the command line (issue 11, acceptance): generated scenario files, sweep specs
and command lines, valid and invalid, run in-process through ``pdav.cli.main``.

For every example: exit code 0, 1, 2 or 130; never a traceback; on failure exactly one
line on stderr of at most 300 characters; nothing written outside ``--out``; after a
failure ``--out`` is as it was (absent, or the user's files untouched). Cheap commands
only (``linearize``, and ``sweep`` with the ``exponents`` analysis, which need no long
integration), so the examples cost milliseconds once the first has compiled.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pdav.cli import main
from pdav.io.output import MARKER

NUMBERS = st.one_of(
    st.sampled_from(
        ["0", "-1", "1e-300", "1e300", "nan", "inf", "-inf", "1e6", "0.5", '"x"', "[1, 2]", "true"]
    ),
    st.floats(min_value=-1e4, max_value=1e4, allow_nan=False).map(repr),
)
VALID = {
    "hold": "0.01",
    "spin": "1000.0",
    "angle_deg": "10.0",
    "duration": "0.02",
    "gamma": "500.0",
    "step": "1e-4",
}


@st.composite
def scenario_bytes(draw) -> bytes:
    if draw(st.integers(0, 9)) == 0:  # not TOML at all, or not UTF-8 text
        return draw(st.one_of(st.binary(max_size=40), st.text(max_size=40).map(str.encode)))
    v = {k: draw(st.one_of(st.just(x), NUMBERS)) if draw(st.booleans()) else x for k, x in VALID.items()}
    text = (
        f"[reference]\nhold = {v['hold']}\nspin = {v['spin']}\n"
        f"segments = [{{ axis = [1.0, 0.0, 0.0], angle_deg = {v['angle_deg']}, "
        f"duration = {v['duration']} }}]\n"
        f"[gains]\ngamma = {v['gamma']}\n[integrator]\nstep = {v['step']}\nsample_rate = 1000.0\n"
    )
    if draw(st.integers(0, 5)) == 0:
        text += draw(st.sampled_from(["[plant]\nmass = -1\n", "unknown = 1\n", "[gains]\nkappa = 2\n"]))
    return (("\ufeff" if draw(st.booleans()) else "") + text).encode()


@st.composite
def spec_text(draw) -> str:
    spins = draw(st.lists(NUMBERS, min_size=1, max_size=3))
    extra = draw(
        st.sampled_from(["", 'format = "zarr"\n', "chunk_points = 0\n", 'scenario = "scenario.toml"\n'])
    )
    return f'analysis = "exponents"\n{extra}[parameters]\n"reference.spin" = [{", ".join(spins)}]\n'


OUTS = st.sampled_from([None, "fresh", "user", "file", "", "deep/a/b", "pdav-own"])


@st.composite
def command(draw):
    which = draw(st.sampled_from(["linearize", "sweep"]))
    if which == "linearize":
        args = ["linearize"]
        if draw(st.booleans()):
            args += ["--omega-d", draw(st.sampled_from(["500", "-1e300", "1e-300", "abc", "0", "2000"]))]
        if draw(st.booleans()):
            args += ["--equilibrium", draw(st.sampled_from(["desired", "antipodal", "middle"]))]
        return args, None
    return ["sweep", "SPEC", "--scheduler", draw(st.sampled_from(["none", "none", "bogus://x"]))], draw(OUTS)


def snapshot(root: Path) -> dict[str, bytes | None]:
    out = {}
    for p in root.rglob("*"):
        out[str(p.relative_to(root))] = p.read_bytes() if p.is_file() and not p.is_symlink() else None
    return out


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    scenario=scenario_bytes(),
    use_scenario=st.booleans(),
    spec=spec_text(),
    cmd=command(),
    json_=st.booleans(),
    force=st.booleans(),
)
def test_fuzz_cli(scenario, use_scenario, spec, cmd, json_, force):
    work = Path(tempfile.mkdtemp(prefix="pdav-fuzz-"))
    here = os.getcwd()
    try:
        (work / "scenario.toml").write_bytes(scenario)
        (work / "spec.toml").write_text(spec)
        (work / "user").mkdir()
        (work / "user" / "notes.txt").write_text("the user's")
        (work / "file").write_text("a file, not a folder")
        (work / "pdav-own").mkdir()
        (work / "pdav-own" / MARKER).write_text("written by pdav\n")
        args, out = cmd
        if args[0] == "sweep" and out is None:
            out_given, out = False, "sweep-out"  # the sweep's default --out, in the current folder
        else:
            out_given = out is not None
        args = [str(work / "spec.toml") if a == "SPEC" else a for a in args]
        if use_scenario and args[0] == "linearize":
            args += ["--scenario", str(work / "scenario.toml")]
        if out_given:
            args += ["--out", str(work / out) if out else ""]
        if force and out_given:
            args += ["--force"]
        if json_:
            args += ["--json"]
        before = snapshot(work)
        stdout, stderr = io.StringIO(), io.StringIO()
        os.chdir(work)
        code = 0
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                main(args)
            except SystemExit as e:
                code = e.code
        os.chdir(here)
        err = stderr.getvalue()
        assert code in (0, 1, 2, 130), (args, code, err)
        assert "Traceback" not in err and "Traceback" not in stdout.getvalue(), (args, err)
        if code != 0:
            assert err.count("\n") == 1 and len(err) <= 300 and err.startswith("pdav: "), (args, err)
        after = snapshot(work)
        changed = {
            k for k in set(before) | set(after) if before.get(k, b"<absent>") != after.get(k, b"<absent>")
        }
        inside = (out or "\0") + os.sep
        made = {str(Path(out).parents[i]) for i in range(len(Path(out).parents) - 1)} if out else set()
        assert all(k == out or k.startswith(inside) or k in made for k in changed), (args, sorted(changed))
        if code != 0:
            assert not changed, (args, sorted(changed), err)  # no partial --out
        elif out == "user" or out == "file" or out == "":
            assert force and out == "user", (args, err)  # refused otherwise
            assert (work / "user" / "notes.txt").read_text() == "the user's"
        elif out is not None:
            assert (work / out / MARKER).is_file() and (work / out / "sweep.nc").is_file()
    finally:
        os.chdir(here)
        shutil.rmtree(work, ignore_errors=True)
