"""The output pipeline (issue 11, items 7, 9, 10, 13): the user's files, checks before work,
write failures, locks, and sweep chunks that are verified on resume.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import xarray as xr
from _cli import hold_claim

from pdav.analysis.robustness import sweep
from pdav.cli import main
from pdav.errors import OutputError, PdavError, ScenarioError
from pdav.io import output
from pdav.io.output import MARKER, overwrite_allowed, read_manifest, write_netcdf
from pdav.io.scenario import paper_scenario
from pdav.report import Section, reproduce

rmod = importlib.import_module("pdav.report.build")
CALLS: list[str] = []


def tiny(sc, out):
    CALLS.append("tiny")
    (out / "summary-of-tiny.txt").write_text("42\n")
    return Section("tiny", "tiny", "", {"x": 1}, files=["summary-of-tiny.txt"])


@pytest.fixture(autouse=True)
def _reset(monkeypatch):
    CALLS.clear()
    monkeypatch.setattr(rmod, "code_digest", lambda: "fixed")


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# -- item 10: the user's files ----------------------------------------------------------


def test_a_users_folder_is_refused_unless_forced(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.json").write_text("my own notes")
    with pytest.raises(PdavError, match="pdav did not write.*--force"):
        reproduce(paper_scenario(), out, {"tiny": tiny})
    assert CALLS == [] and listing(out) == ["summary.json"]
    with overwrite_allowed():
        reproduce(paper_scenario(), out, {"tiny": tiny})
    # pdav's summary replaces the same-named file; the folder does not become pdav's,
    # so a later run is refused again rather than deleting the user's other files
    assert (out / "summary-of-tiny.txt").read_text() == "42\n"
    assert not (out / MARKER).exists()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(PdavError, match="--force"):
        reproduce(paper_scenario(), out, {"tiny": tiny})


def test_a_pdav_folder_is_replaced_and_the_users_files_kept(tmp_path):
    """Issue 25: a rerun replaces what pdav wrote (its manifest) and keeps the rest."""
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, {"tiny": tiny})
    assert (out / MARKER).is_file() and "summary.json" in read_manifest(out)
    pdavs = sorted(p.name for p in out.iterdir())
    (out / "my_notes.txt").write_text("the user's")
    (out / "mine").mkdir()
    (out / "mine" / "a.txt").write_text("also the user's")
    (out / "summary-of-tiny.txt").write_text("stale: pdav's own, replaced")
    inode = out.stat().st_ino
    reproduce(paper_scenario(), out, {"tiny": tiny})
    assert out.stat().st_ino != inode  # swapped whole: pdav's files never a mix of two runs
    assert (out / "my_notes.txt").read_text() == "the user's"
    assert (out / "mine" / "a.txt").read_text() == "also the user's"
    assert (out / "summary-of-tiny.txt").read_text() == "42\n"
    assert sorted(p.name for p in out.iterdir()) == sorted([*pdavs, "mine", "my_notes.txt"])
    assert "my_notes.txt" not in read_manifest(out)  # still the user's on the next run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]  # no stage or old folder left


def test_a_run_that_would_write_a_users_name_is_refused(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, {"tiny": tiny})
    manifest = (out / MARKER).read_text()
    (out / MARKER).write_text(manifest.replace("summary-of-tiny.txt\n", ""))  # now the user's
    (out / "summary-of-tiny.txt").write_text("the user's, by that name")
    with pytest.raises(PdavError, match="not pdav's.*move it away"):
        reproduce(paper_scenario(), out, {"tiny": tiny})
    assert (out / "summary-of-tiny.txt").read_text() == "the user's, by that name"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_a_folder_of_an_older_pdav_is_replaced_whole(tmp_path):
    out = tmp_path / "rep"
    out.mkdir()
    (out / MARKER).write_text("written by pdav; replaced whole by its next run\n")  # no manifest
    (out / "old-result.txt").write_text("an older pdav's")
    assert read_manifest(out) is None
    reproduce(paper_scenario(), out, {"tiny": tiny})
    assert not (out / "old-result.txt").exists() and read_manifest(out)


def test_empty_and_current_folder_outs_are_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for out in ("", ".", str(tmp_path.parent)):
        with pytest.raises(SystemExit) as e:
            main(["sweep", "no-such-spec.toml", "--out", out])
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.count("\n") == 1 and "current folder" in err, (out, err)
    assert list(tmp_path.iterdir()) == []


def test_force_is_a_cli_option_of_every_command_with_out(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('analysis = "exponents"\n[parameters]\n"reference.spin" = [1000.0]\n')
    out = tmp_path / "mine"
    out.mkdir()
    (out / "data.csv").write_text("1,2\n")
    with pytest.raises(SystemExit) as e:
        main(["sweep", str(spec), "--scheduler", "none", "--out", str(out)])
    assert e.value.code == 2 and "--force" in capsys.readouterr().err
    main(["sweep", str(spec), "--scheduler", "none", "--out", str(out), "--force", "--json"])
    assert json.loads(capsys.readouterr().out)["computed_chunks"] == 1
    assert (out / "data.csv").read_text() == "1,2\n" and (out / "sweep.nc").is_file()
    from typer.main import get_command

    from pdav.cli._app import app

    for name, cmd in get_command(app).commands.items():
        opts = {o for p in cmd.params for o in p.opts}
        assert ("--out" in opts) == ("--force" in opts), name


def test_a_second_run_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "rep"
    holder = hold_claim(out)
    try:
        with pytest.raises(PdavError, match="in use by another pdav run"):
            reproduce(paper_scenario(), out, {"tiny": tiny})
        assert CALLS == []
    finally:
        holder.kill()
        holder.wait()
    reproduce(paper_scenario(), out, {"tiny": tiny})  # the lock dies with its process
    assert CALLS == ["tiny"]


# -- item 7: checks before work ---------------------------------------------------------


def test_too_little_disk_space_is_refused_before_work(tmp_path, monkeypatch):
    monkeypatch.setattr(output, "_free_bytes", lambda p: 2**20)
    with pytest.raises(PdavError, match="MiB free, the run needs about"):
        reproduce(paper_scenario(), tmp_path / "rep", {"tiny": tiny})
    assert CALLS == [] and list(tmp_path.iterdir()) == []


def test_unwritable_parent_stages_inside_the_folder(tmp_path, monkeypatch):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, {"tiny": tiny})
    real = os.access

    def access(path, mode, **kw):  # the tests run as root, who may write anywhere
        return False if os.path.abspath(path) == str(tmp_path) and mode & os.W_OK else real(path, mode, **kw)

    monkeypatch.setattr(os, "access", access)
    before = set(tmp_path.iterdir())
    (out / "tiny.old").write_text("x")
    reproduce(paper_scenario(), out, {"tiny": tiny})
    assert set(tmp_path.iterdir()) == before  # nothing written beside the folder
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]


def test_zarr_without_zarr_is_refused_when_the_spec_is_read():
    if importlib.util.find_spec("zarr") is not None:
        pytest.skip("zarr is installed here")
    with pytest.raises(ScenarioError, match="needs the zarr package"):
        sweep.parse_sweep_spec({"format": "zarr"})


# -- item 9: write failures ---------------------------------------------------------------


def test_file_size_limit_gives_one_error_and_nothing_partial(tmp_path):
    script = textwrap.dedent(f"""
        import resource, signal, sys
        import numpy as np, xarray as xr
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # what pdav's main() does
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
        from pdav.errors import OutputError
        from pdav.io.output import staged_output, write_netcdf
        ds = xr.Dataset({{"a": (("x",), np.random.default_rng(0).random(200_000))}})
        try:
            with staged_output({str(tmp_path / "out")!r}) as st:
                write_netcdf(ds, st / "big.nc")
        except OutputError as e:
            print(e)
            sys.exit(1)
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert "cannot write" in p.stdout and "File too large" in p.stdout and p.stderr == ""
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a stage nor a temp file


def test_json_to_a_full_device_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text('analysis = "exponents"\n[parameters]\n"reference.spin" = [1000.0]\n')
    full = open("/dev/full", "w")  # noqa: SIM115 - closed below
    monkeypatch.setattr(sys, "stdout", full)
    try:
        with pytest.raises(SystemExit) as e:
            main(["sweep", str(spec), "--scheduler", "none", "--out", str(tmp_path / "o"), "--json"])
    finally:
        full.close()
    err = capsys.readouterr().err
    assert e.value.code == 1 and err.count("\n") == 1
    assert "cannot write to standard output: No space left on device" in err


def test_netcdf_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    ds = xr.Dataset({"a": (("x",), np.arange(3.0))})

    def fail(fd, data):
        raise OSError(28, "No space left on device")

    write_netcdf(ds, tmp_path / "ok.nc")
    assert xr.open_dataset(tmp_path / "ok.nc", engine="h5netcdf")["a"].values.tolist() == [0, 1, 2]
    monkeypatch.setattr(output.os, "fsync", lambda fd: fail(fd, None))
    with pytest.raises(OutputError, match="No space left on device"):
        write_netcdf(ds, tmp_path / "bad.nc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.nc"]


# -- item 13: sweep chunks verified on resume -------------------------------------------

SPEC = {
    "analysis": "convergence",
    "chunk_points": 1,
    "parameters": {"gains.gamma": [400.0, 500.0], "model.inertia_scale": [0.9, 1.1]},
    "flow": {"horizon": 0.04, "step": 1e-4, "tol": 1e-3, "saddle_radius": 0.05, "chunk_size": 8},
    "convergence": {"points": 4, "spins": [1000.0, -1000.0]},
}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    spec = sweep.parse_sweep_spec(SPEC)
    out = tmp_path_factory.mktemp("sweep") / "out"
    run = sweep.run_sweep(spec, out)
    return spec, out, run.dataset.load()


def _chunk(out, k):
    return out / "chunks" / f"chunk_{k:05d}.nc"


def test_damaged_chunks_are_recomputed(swept, tmp_path):
    import shutil

    spec, first, ref = swept
    out = tmp_path / "out"
    shutil.copytree(first, out)
    _chunk(out, 0).write_bytes(_chunk(out, 0).read_bytes()[:200])  # truncated
    _chunk(out, 1).write_bytes(b"garbage" * 100)
    _chunk(out, 2).write_bytes(b"")  # empty
    with xr.open_dataset(_chunk(out, 3), engine="h5netcdf") as d:  # an edited value
        d = d.load()
    d["fraction_converged"].values[:] = 0.123
    d.to_netcdf(_chunk(out, 3), engine="h5netcdf")
    assert "fraction_diverged" in d
    with pytest.warns(UserWarning, match="4 stored chunk.*failed verification.*recomputing"):
        run = sweep.run_sweep(spec, out)
    assert run.computed_chunks == 4 and run.reused_chunks == 0
    xr.testing.assert_identical(run.dataset.load(), ref)
    assert not [p for p in out.rglob("*.tmp")]
    again = sweep.run_sweep(spec, out)  # and they verify now
    assert again.computed_chunks == 0


def test_chunk_that_is_a_folder_or_a_link(swept, tmp_path):
    import shutil

    spec, first, ref = swept
    out = tmp_path / "out"
    shutil.copytree(first, out)
    target = tmp_path / "elsewhere.nc"
    target.write_bytes(_chunk(out, 1).read_bytes())
    _chunk(out, 1).unlink()
    _chunk(out, 1).symlink_to(target)
    with pytest.warns(UserWarning, match="symbolic link"):
        run = sweep.run_sweep(spec, out)
    assert run.computed_chunks == 1 and not _chunk(out, 1).is_symlink()
    assert target.read_bytes()  # the link's target is left alone
    _chunk(out, 2).unlink()
    _chunk(out, 2).mkdir()
    with pytest.raises(ScenarioError, match="is a folder, not a chunk"):
        sweep.run_sweep(spec, out)


def test_no_diverged_trajectories_in_a_sane_sweep(swept):
    _, _, ref = swept
    assert float(ref["fraction_diverged"].max()) == 0.0


def test_interrupt_while_writing_a_chunk_leaves_no_temporary_file(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('analysis = "exponents"\n[parameters]\n"reference.spin" = [1000.0, 900.0]\n')
    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import os, signal, time
        def interrupted_fsync(fd):  # SIGTERM arrives while a chunk is being written
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)
        os.fsync = interrupted_fsync
        from pdav.cli import main
        main(["sweep", {str(spec)!r}, "--scheduler", "none", "--out", {str(out)!r}])
    """)
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert p.returncode == 130 and p.stderr.strip() == "pdav: interrupted", p.stderr
    assert listing(tmp_path) == ["spec.toml"]  # no temp file, no stage, no empty --out


def test_a_failed_run_removes_the_folders_it_created(tmp_path):
    from pdav.io.output import claim_output, release_outputs

    claim_output(tmp_path / "deep" / "a" / "out")
    assert (tmp_path / "deep" / "a" / "out" / MARKER).is_file()
    release_outputs(success=False)
    assert list(tmp_path.iterdir()) == []


def test_a_rerun_of_a_command_keeps_the_users_file(tmp_path, capsys):
    """Issue 25 item 3, from the command line: pdav simulate --out R; a note in R; again."""
    out = tmp_path / "R"
    args = ["simulate", "--segment-duration", "0.05", "--out", str(out), "--json"]
    main(args)
    (out / "my_notes.txt").write_text("n\n")
    main(args)
    assert (out / "my_notes.txt").read_text() == "n\n"
    assert (out / "simulation.nc").is_file() and "my_notes.txt" not in read_manifest(out)
    capsys.readouterr()
    (out / MARKER).write_text((out / MARKER).read_text().replace("summary.json\n", ""))
    with pytest.raises(SystemExit) as e:  # summary.json is now the user's: refused, kept
        main(args)
    assert e.value.code == 2 and "not pdav's" in capsys.readouterr().err
    assert (out / "my_notes.txt").is_file() and (out / "summary.json").is_file()


def test_another_command_does_not_replace_a_commands_folder(tmp_path, capsys):
    """Issue 27 item 1: ``pdav simulate --out R; echo n > R/my_notes.txt; pdav montecarlo
    --out R`` lost simulate's results and the note; now it is refused before any work."""
    out = tmp_path / "R"
    main(["simulate", "--segment-duration", "0.05", "--out", str(out), "--json"])
    (out / "my_notes.txt").write_text("n\n")
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(["export", "mjcf", "--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "holds the results of `pdav simulate`" in err and err.count("\n") == 1
    assert sorted(p.name for p in out.iterdir()) == before
    main(["simulate", "--segment-duration", "0.05", "--out", str(out), "--json"])  # the same command may
    assert (out / "my_notes.txt").read_text() == "n\n"
