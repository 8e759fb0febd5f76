"""Hardening, third pass (issue 27), items 6 and 7: ``--out`` on a mount point, and a run
into a folder inside another pdav folder.

6. A mount point cannot be renamed (``Device or resource busy``) and a stage beside it on
   the parent's file system cannot be renamed into it (``Invalid cross-device link``); both
   failed after all the work, and Monte Carlo left ``chunks/`` behind that its rerun then
   refused. The stage now goes inside such a folder and its files are moved in one by one.
7. ``pdav reproduce --out NA/rep`` while ``pdav simulate --out NA`` finished: the outer run
   replaced NA whole and the inner one lost its folder. A run now holds a shared lock on
   every pdav folder above its own, so the two cannot overlap.
"""

from __future__ import annotations

import os

import pytest
from _cli import hold_claim

from pdav.errors import PdavError
from pdav.io import output
from pdav.io.output import MARKER, claim_output, read_manifest, release_outputs, staged_output


def _write(out, **files) -> None:
    with staged_output(out) as stage:
        for name, text in files.items():
            (stage / name).write_text(text)


@pytest.fixture(autouse=True)
def _released():
    yield
    release_outputs(success=True)


def test_a_folder_inside_a_pdav_folder_being_written_is_refused(tmp_path):
    outer = tmp_path / "NA"
    _write(outer, a="1")  # a pdav folder (it holds the marker)
    holder = hold_claim(outer)
    try:
        with pytest.raises(PdavError, match=r"is inside .*NA, which another pdav run is writing"):
            claim_output(outer / "rep")
        assert not (outer / "rep").exists()
    finally:
        holder.kill()
        holder.wait()
    _write(outer / "rep", b="2")  # once the outer run has ended
    assert (outer / "rep" / "b").read_text() == "2"


def test_a_pdav_folder_with_a_run_inside_it_is_not_replaced(tmp_path):
    outer = tmp_path / "NA"
    _write(outer, a="1")
    holder = hold_claim(outer / "rep")
    try:
        with pytest.raises(PdavError, match="in use by another pdav run"):
            claim_output(outer)
    finally:
        holder.kill()
        holder.wait()
    _write(outer, a="3")  # the inner folder, now the user's entry of NA, is kept
    assert (outer / "a").read_text() == "3" and (outer / "rep").is_dir()


def test_a_process_may_write_inside_its_own_folder(tmp_path):
    outer = tmp_path / "NA"
    _write(outer, a="1")
    claim_output(outer)
    _write(outer / "sub", b="2")  # no deadlock on its own claim
    assert (outer / "sub" / "b").read_text() == "2"


def test_a_mount_point_is_written_in_place(tmp_path, monkeypatch):
    # the tests cannot mount; a folder on another device takes the same path as a mount point
    out = tmp_path / "mnt"
    out.mkdir()
    real_stat = os.stat

    def stat(p, *a, **kw):
        st = real_stat(p, *a, **kw)
        if os.path.abspath(p) == str(out):
            return os.stat_result((*st[:2], st.st_dev + 1, *st[3:]))
        return st

    monkeypatch.setattr(os, "stat", stat)
    assert not output._can_swap(out)
    _write(out, a="1", b="2")
    assert read_manifest(out) == {"a", "b"}
    (out / "mine.txt").write_text("the user's")
    _write(out, a="3")  # b was pdav's and this run does not write it: it goes, as a swap drops it
    assert sorted(os.listdir(out)) == sorted([MARKER, "a", "mine.txt"])
    assert (out / "a").read_text() == "3" and read_manifest(out) == {"a"}
    assert not [n for n in os.listdir(tmp_path) if ".tmp-" in n or ".old-" in n]


def test_a_failed_run_into_an_empty_folder_leaves_it_empty(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    with pytest.raises(RuntimeError), staged_output(out) as stage:
        (stage / "x").write_text("half")
        raise RuntimeError("the computation failed")
    assert os.listdir(out) == []


def test_a_folder_a_failed_run_marked_is_its_own_on_rerun(tmp_path):
    # a Monte Carlo killed after some chunks: the folder holds chunks and the marker
    out = tmp_path / "mc"
    out.mkdir()
    with pytest.raises(RuntimeError), staged_output(out, keep=("chunks",)):
        (out / "chunks").mkdir()
        (out / "chunks" / "chunk_00000.nc").write_text("done")
        raise RuntimeError("killed")
    assert (out / MARKER).is_file()
    with staged_output(out, keep=("chunks",)) as stage:  # not refused as the user's folder
        (stage / "montecarlo.json").write_text("{}")
    assert (out / "chunks" / "chunk_00000.nc").read_text() == "done"
    assert read_manifest(out) == {"chunks", "montecarlo.json"}
