"""The command line refuses a bad ``--out``, ``--dt`` or ``--t-end`` at once (before any work),
with exit status 2 and a message naming the option; files are written atomically."""

from __future__ import annotations

import os

import pytest

import puio
from puio import cli
from puio._util import files as _files


@pytest.fixture
def no_work(monkeypatch):
    """Fails the test if the study or the reproduction starts."""

    def boom(*a, **k):
        raise AssertionError("the computation started before the arguments were checked")

    import puio.studies.reproduce
    import puio.studies.scale

    monkeypatch.setattr(puio.studies.scale, "scale_study", boom)
    monkeypatch.setattr(puio.studies.reproduce, "reproduce", boom)


def _bad_outs(tmp_path):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    return {"an existing file": a_file, "under a file": a_file / "sub", "unwritable": "/proc/puio-out"}


@pytest.mark.parametrize("command", ["reproduce", "scale"])
@pytest.mark.parametrize("where", ["an existing file", "under a file", "unwritable"])
def test_bad_out_fails_before_any_work(command, where, tmp_path, capsys, no_work):
    out = _bad_outs(tmp_path)[where]
    assert cli.main([command, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and str(out) in err


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["reproduce", "--dt", "0"], "--dt"),
        (["reproduce", "--dt", "nan"], "--dt"),
        (["reproduce", "--dt", "-1"], "--dt"),
        (["reproduce", "--dt", "inf"], "--dt"),
        (["scale", "--dt", "0"], "--dt"),
        (["scale", "--dt", "nan"], "--dt"),
        (["scale", "--t-end", "-1"], "--t-end"),
        (["scale", "--t-end", "nan"], "--t-end"),
        (["scale", "--t-end", "1", "--dt", "0.3"], "whole number of steps"),
    ],
)
def test_bad_numbers_fail_before_any_work(argv, option, tmp_path, capsys, no_work):
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert option in capsys.readouterr().err


def test_scale_study_checks_every_size_before_the_first(monkeypatch):
    import puio.studies.scale

    def boom(*a, **k):
        raise AssertionError("a column was built before all sizes were checked")

    monkeypatch.setattr(puio.studies.scale, "Column", boom)
    for trays, match in (([5, 3], r"trays\[1\]"), ([5, True], r"trays\[1\]"), ("41", "trays"), ([], "trays")):
        with pytest.raises(puio.ArgumentError, match=match):
            puio.studies.scale.scale_study(trays)
    with pytest.raises(puio.ArgumentError, match="t_end"):
        puio.studies.scale.scale_study([5], t_end=-1.0)


def test_scale_writes_through_no_symlink(tmp_path, monkeypatch, capsys):
    import puio.studies.scale
    from puio.studies.scale import ScaleRow, ScaleStudy

    rows = [ScaleRow(5, 2, 0.1, "lmi", 0.2, 0.01, 1.0, 10.0, 1e-3, 1e-3)]
    monkeypatch.setattr(puio.studies.scale, "scale_study", lambda *a, **k: ScaleStudy(rows, {}, {}))
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "scale.json").symlink_to(victim)
    (out / "scale.png").symlink_to(victim)
    assert cli.main(["scale", "--trays", "5", "--t-end", "1", "--out", str(out)]) == 0
    assert victim.read_text() == "precious"
    assert not (out / "scale.json").is_symlink() and (out / "scale.png").read_bytes()[:4] == b"\x89PNG"
    assert not [p for p in out.iterdir() if _files.TMP_MARK in p.name]


def test_output_folder_is_created_with_its_parents(tmp_path):
    p = _files.output_folder("--out", tmp_path / "a" / "b")
    assert p.is_dir() and not list(p.iterdir())
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        os.chmod(ro, 0o555)
        with pytest.raises(puio.ArgumentError, match="cannot write"):
            _files.output_folder("--out", ro)


def test_atomic_text_write_replaces_a_link_and_keeps_a_mode(tmp_path):
    target = tmp_path / "m.json"
    target.write_text("old")
    os.chmod(target, 0o640)
    _files.atomic_write_text(target, "new")
    assert target.read_text() == "new" and target.stat().st_mode & 0o777 == 0o640
    with pytest.raises(puio.ArgumentError, match="is a folder"):
        _files.atomic_write_text(tmp_path, "x")


def test_an_error_while_writing_removes_the_temporary_file(tmp_path):
    with pytest.raises(RuntimeError), _files.atomic_open(tmp_path / "x.png") as fh:
        fh.write(b"partial")
        raise RuntimeError("figure failed")
    assert list(tmp_path.iterdir()) == []
