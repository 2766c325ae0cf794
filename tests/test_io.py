"""Reliability of load/save: nothing in a file is trusted, writes are atomic and
leave nothing behind, file modes follow the umask, symlinks are not followed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile

import numpy as np
import pytest

import puio
from puio import io
from puio._util import files as _files


@pytest.fixture(scope="module")
def observer():
    return puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)


@pytest.fixture(scope="module")
def stored(observer, tmp_path_factory):
    path = tmp_path_factory.mktemp("obs") / "observer.npz"
    puio.save(observer, path)
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _write(path, arrays):
    np.savez(path, **arrays)
    return path


def _refused(path, match, cls=puio.ArgumentError):
    with pytest.raises(cls, match=match) as info:
        puio.load(path)
    assert str(path) in str(info.value), "the error must name the file"
    return str(info.value)


# --- tampered observers: guarantees recomputed from the matrices -----------------------------------


def test_a_tampered_observer_is_refused_not_certified(stored, tmp_path):
    path = _write(tmp_path / "t.npz", {**stored, "N": -stored["N"], "g_decay": np.array(1e9)})
    msg = _refused(path, "stored guarantee decay")
    assert "1e+09" in msg and "altered" in msg


def test_negated_gains_with_the_old_guarantees_are_refused(stored, tmp_path):
    _refused(_write(tmp_path / "t.npz", {**stored, "N": -stored["N"]}), "stored guarantee decay")


def test_a_stored_radius_that_lies_is_refused(stored, tmp_path):
    _refused(_write(tmp_path / "t.npz", {**stored, "g_radius": np.array(1.0)}), "stored guarantee radius")


def test_per_vertex_guarantees_that_lie_are_refused(observer, stored, tmp_path):
    # the per-vertex details are recomputed from the matrices too: a file that lies about them is refused
    path = _write(tmp_path / "t.npz", {**stored, "g_spectral_abscissa": stored["g_spectral_abscissa"] + 5})
    _refused(path, "stored guarantee spectral_abscissa")
    back = puio.load(_write(tmp_path / "ok.npz", stored))
    Lam = back.error_matrices()
    assert np.allclose(back.guarantees.spectral_abscissa, [np.linalg.eigvals(A).real.max() for A in Lam])


def test_a_non_positive_definite_P_is_refused(stored, tmp_path):
    _refused(_write(tmp_path / "t.npz", {**stored, "P": -stored["P"]}), "positive definite")


def test_U_M_that_do_not_solve_UE_MC_I_are_refused(stored, tmp_path):
    _refused(_write(tmp_path / "t.npz", {**stored, "U": 2 * stored["U"]}), r"U E \+ M C = I")


# --- dtypes, shapes, finiteness, keys, header ----------------------------------------------------


@pytest.mark.parametrize(
    ("change", "match", "cls"),
    [
        (lambda a: a.astype(object), "dtype object", puio.ArgumentError),
        (lambda a: a.astype(complex), "dtype complex128", puio.ArgumentError),
        (lambda a: a.astype(bool), "must hold real numbers", puio.ArgumentError),
        (lambda a: a.astype(str), "must hold real numbers", puio.ArgumentError),
        (lambda a: a * np.nan, "must be finite", puio.ArgumentError),
        (lambda a: a * np.inf, "must be finite", puio.ArgumentError),
        (lambda a: a[:, :3], "must have shape", puio.DimensionError),
        (lambda a: a[0], "must have shape", puio.DimensionError),
        (lambda a: np.zeros((4, 0, 0)), "must have shape", puio.DimensionError),
    ],
)
def test_bad_arrays_are_refused_naming_file_and_array(stored, tmp_path, change, match, cls):
    with np.errstate(invalid="ignore"):
        bad = change(stored["N"])
    msg = _refused(_write(tmp_path / "t.npz", {**stored, "N": bad}), match, cls)
    assert "N" in msg


def test_float32_files_load_converted(observer, stored, tmp_path):
    arrays = {k: (v.astype(np.float32) if v.dtype == np.float64 and v.ndim else v) for k, v in stored.items()}
    # float32 rounding changes the recomputed guarantees: store those of the rounded matrices
    back = puio.PIObserver(
        **{k: arrays[k] for k in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "offset", "E", "C")},
        scheduler=observer.scheduler,
        guarantees=observer.guarantees,
    )
    from puio.observers.pi_file import _recomputed

    g = _recomputed(back)
    arrays.update(g_decay=np.array(g.decay), g_radius=np.array(g.radius))
    try:
        loaded = puio.load(_write(tmp_path / "f32.npz", arrays))
    except puio.ArgumentError as exc:  # float32 rounding breaks what the file derives: then refused, clearly
        assert "U E + M C = I" in str(exc) or "altered or damaged" in str(exc)
        return
    assert loaded.N.dtype == np.float64
    np.testing.assert_allclose(loaded.N, observer.N, rtol=1e-6, atol=1e-6 * np.abs(observer.N).max())


@pytest.mark.parametrize("key", ["N", "P", "requested", "g_decay", "design_time", "sched_offset", "sched_signals"])
def test_a_missing_array_is_named(stored, tmp_path, key):
    arrays = {k: v for k, v in stored.items() if k != key}
    _refused(_write(tmp_path / "t.npz", arrays), f"'{key}' is missing")


@pytest.mark.parametrize(
    ("version", "match"),
    [
        (np.array("2"), "must be one integer"),
        (np.array(2.0), "must be one integer"),
        (np.array([2, 2]), "must be one integer"),
        (np.array(True), "must be one integer"),
        (np.array(99), "newer than this puio reads"),
        (np.array(0), "versions start at 1"),
        (np.array(-(2**62)), "versions start at 1"),
    ],
)
def test_bad_versions_are_refused(stored, tmp_path, version, match):
    _refused(_write(tmp_path / "t.npz", {**stored, "__version__": version}), match)


def test_missing_or_bad_header_entries(stored, tmp_path):
    _refused(_write(tmp_path / "a.npz", {k: v for k, v in stored.items() if k != "__version__"}), "__version__")
    _refused(_write(tmp_path / "b.npz", {k: v for k, v in stored.items() if k != "__format__"}), "__format__")
    _refused(_write(tmp_path / "c.npz", {**stored, "__kind__": np.array(3)}), "__kind__")
    _refused(_write(tmp_path / "d.npz", {**stored, "__format__": np.array("other")}), "not a puio-npz file")


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (np.array("[" * 100_000), "not valid JSON"),
        (np.array("{not json"), "not valid JSON"),
        (np.array("[1, 2]"), "JSON object"),
        (np.array(3.0), "single string"),
    ],
)
def test_bad_json_is_refused(stored, tmp_path, value, match):
    _refused(_write(tmp_path / "t.npz", {**stored, "requested": value}), match)


@pytest.mark.parametrize(
    ("signals", "match"),
    [
        (np.array(["u:0", "w:1"]), "not 'u:i' or 'y:i'"),
        (np.array(["u:0", "u:-1"]), "not 'u:i' or 'y:i'"),
        (np.array(["u:0", "u:99999999999999"]), "not 'u:i' or 'y:i'"),
        (np.array([0, 1]), "strings"),
    ],
)
def test_bad_scheduler_signals_are_refused(stored, tmp_path, signals, match):
    _refused(_write(tmp_path / "t.npz", {**stored, "sched_signals": signals}), match)


def test_other_kinds_check_their_arrays(tmp_path):
    sys_ = puio.examples.paper()
    for obj, key in ((sys_, "A"), (sys_.vertex(0), "A")):
        path = tmp_path / f"{type(obj).__name__}.npz"
        puio.save(obj, path)
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
        _refused(_write(tmp_path / "bad.npz", {**arrays, key: arrays[key].astype(complex)}), "complex")
        _refused(_write(tmp_path / "bad.npz", {**arrays, key: arrays[key][..., :2]}), "shape", puio.DimensionError)


def test_simulation_results_check_rows_and_times(observer, tmp_path):
    res = puio.simulate(puio.examples.paper(), observer, t_end=1.0, dt=0.1, u=[0.0, 0.0], d=[0.0, 0.0])
    path = tmp_path / "r.npz"
    puio.save(res, path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    _refused(_write(tmp_path / "b.npz", {**arrays, "x": arrays["x"][:-1]}), "rows", puio.DimensionError)
    _refused(_write(tmp_path / "b.npz", {**arrays, "t": arrays["t"][::-1].copy()}), "increasing")
    _refused(_write(tmp_path / "b.npz", {k: v for k, v in arrays.items() if k != "dhat"}), "both present")
    _refused(_write(tmp_path / "b.npz", {k: v for k, v in arrays.items() if k != "y"}), "'y' is missing")
    back = puio.load(path)
    assert np.array_equal(back.xhat, res.xhat)


def test_not_a_zip_and_damaged_zips(stored, tmp_path):
    (tmp_path / "text.npz").write_text("hello")
    _refused(tmp_path / "text.npz", "not a .npz zip archive")
    good = _write(tmp_path / "good.npz", stored)
    raw = good.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2] + raw[-200:])  # central directory kept, members cut
    with pytest.raises(puio.ArgumentError, match=str(cut)):
        puio.load(cut)
    np.save(tmp_path / "single.npy", np.zeros(3))
    os.replace(tmp_path / "single.npy", tmp_path / "single.npz")
    _refused(tmp_path / "single.npz", "not a .npz zip archive")
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as zf:
        zf.writestr("readme.txt", "hi")
    _refused(tmp_path / "other.npz", "not a .npy array")


# --- size limits (zip bombs, lying headers) ------------------------------------------------------


def test_a_zip_bomb_is_refused_before_inflating(stored, tmp_path):
    path = tmp_path / "bomb.npz"
    chunk = bytes(2**24)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for k, v in stored.items():
            with zf.open(k + ".npy", "w") as fh:
                np.lib.format.write_array(fh, v)
        with zf.open("X.npy", "w", force_zip64=True) as fh:  # 1.2 GB of zeros, about 1.2 MB on disk
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (72 * 2**21,)})
            for _ in range(72):
                fh.write(chunk)
    assert path.stat().st_size < 5 * 2**20
    _refused(path, "more than the limit of 1024 MiB")
    with pytest.raises(puio.ArgumentError, match="max_bytes"):
        puio.load(path, max_bytes=-1)


def test_a_header_declaring_5e12_elements_is_refused(stored, tmp_path):
    path = tmp_path / "hdr.npz"
    with zipfile.ZipFile(path, "w") as zf:
        for k, v in stored.items():
            if k != "N":
                with zf.open(k + ".npy", "w") as fh:
                    np.lib.format.write_array(fh, v)
        with zf.open("N.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (5 * 10**12,)})
            fh.write(bytes(800))
    _refused(path, "declares shape")


def test_the_limit_is_configurable(observer, tmp_path):
    path = tmp_path / "o.npz"
    puio.save(observer, path)
    with pytest.raises(puio.ArgumentError, match="more than the limit"):
        puio.load(path, max_bytes=1000)
    assert puio.load(path, max_bytes=10**6).decay == observer.decay
    with pytest.raises(puio.ArgumentError, match="max_bytes"):
        puio.load(path, max_bytes=True)


def test_bad_path_arguments(observer, tmp_path):
    for bad in (3, None, b"x.npz"):
        with pytest.raises(puio.ArgumentError, match="`path` must be a str or Path"):
            puio.load(bad)
        with pytest.raises(puio.ArgumentError, match="`path` must be a str or Path"):
            puio.save(observer, bad)
    with pytest.raises(puio.ArgumentError, match="must end in .npz"):
        puio.save(observer, tmp_path / "x.txt")
    with pytest.raises(puio.ArgumentError, match="no file"):
        puio.load(tmp_path / "none.npz")


# --- save: temporary files, modes, symlinks ------------------------------------------------------


def _temps(folder):
    return [p.name for p in folder.iterdir() if _files.TMP_MARK in p.name]


def test_save_leaves_no_temp_file_when_it_fails(observer, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(KeyboardInterrupt):
        puio.save(observer, tmp_path / "o.npz")
    assert _temps(tmp_path) == [] and not (tmp_path / "o.npz").exists()


def test_a_stale_temp_file_of_a_dead_process_is_swept(observer, tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    stale = tmp_path / f".o.npz{_files.TMP_MARK}{pid}-0"
    stale.write_bytes(b"x" * 1000)
    alive = tmp_path / f".o.npz{_files.TMP_MARK}{os.getppid()}-0"  # a live process: kept while young
    alive.write_bytes(b"x")
    old = tmp_path / f".o.npz{_files.TMP_MARK}{os.getppid()}-1"  # a live pid, but old: swept
    old.write_bytes(b"x")
    past = time.time() - 2 * _files.STALE_AFTER_S
    os.utime(old, (past, past))
    other = tmp_path / f".other.npz{_files.TMP_MARK}{pid}-0"  # another file's: not touched
    other.write_bytes(b"x")
    puio.save(observer, tmp_path / "o.npz")
    assert sorted(_temps(tmp_path)) == sorted([alive.name, other.name])


def test_kill_9_during_save_then_the_next_save_cleans_up(observer, tmp_path):
    code = textwrap.dedent(
        f"""
        import os, numpy as np, puio, sys
        obs = puio.load({str(tmp_path / "o.npz")!r})
        real = np.savez
        def slow(fh, **arrays):
            fh.write(b"partial")
            fh.flush()
            print("writing", flush=True)
            import time; time.sleep(60)
        np.savez = slow
        puio.save(obs, {str(tmp_path / "o.npz")!r})
        """
    )
    puio.save(observer, tmp_path / "o.npz")
    before = (tmp_path / "o.npz").read_bytes()
    with subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) as proc:
        try:
            assert proc.stdout.readline().strip() == "writing"
            proc.send_signal(signal.SIGKILL)
            proc.wait(30)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert len(_temps(tmp_path)) == 1, "the killed save left its temporary file (it cannot clean up)"
    assert (tmp_path / "o.npz").read_bytes() == before, "the target must be untouched"
    puio.save(observer, tmp_path / "o.npz")
    assert _temps(tmp_path) == []


def test_new_files_follow_the_umask_and_existing_modes_are_kept(observer, tmp_path):
    old = os.umask(0o027)
    try:
        puio.save(observer, tmp_path / "new.npz")
        assert (tmp_path / "new.npz").stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(old)
    target = tmp_path / "existing.npz"
    puio.save(observer, target)
    os.chmod(target, 0o644)
    old = os.umask(0o077)
    try:
        puio.save(observer, target)
    finally:
        os.umask(old)
    assert target.stat().st_mode & 0o777 == 0o644


def test_save_replaces_a_symlink_and_leaves_its_target_alone(observer, tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "o.npz"
    link.symlink_to(victim)
    puio.save(observer, link)
    assert victim.read_text() == "precious"
    assert not link.is_symlink() and puio.load(link).decay == observer.decay


def test_save_refuses_a_folder_and_a_missing_folder(observer, tmp_path):
    (tmp_path / "d.npz").mkdir()
    with pytest.raises(puio.ArgumentError, match="is a folder"):
        puio.save(observer, tmp_path / "d.npz")
    with pytest.raises(puio.ArgumentError, match="does not exist"):
        puio.save(observer, tmp_path / "nope" / "o.npz")


def test_save_to_an_unwritable_folder_is_a_puio_error(observer, tmp_path):
    with pytest.raises(puio.ArgumentError, match="cannot write|does not exist"):
        puio.save(observer, "/proc/o.npz")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        os.chmod(ro, 0o555)
        with pytest.raises(puio.ArgumentError, match="cannot write"):
            puio.save(observer, ro / "o.npz")


def test_concurrent_saves_of_one_file_from_threads(observer, tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda _: puio.save(observer, tmp_path / "o.npz"), range(8)))
    assert _temps(tmp_path) == [] and puio.load(tmp_path / "o.npz").decay == observer.decay


def test_register_refuses_reserved_kind_names():
    with pytest.raises(puio.ArgumentError):
        io.register("", object, lambda o: {}, lambda d: None)


def test_flipped_bits_load_the_same_values_or_are_refused(tmp_path):
    """Any single flipped bit: a puio error, or (a flip in a timestamp, a padding byte) the same
    arrays; the CRC of every member is checked, so no value changes silently."""
    sys_ = puio.examples.paper()
    path = tmp_path / "s.npz"
    puio.save(sys_, path)
    blob = path.read_bytes()
    rng = np.random.default_rng(1)
    outcomes = {"same": 0, "refused": 0}
    for _ in range(300):
        b = bytearray(blob)
        b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        bad = tmp_path / "flip.npz"
        bad.write_bytes(bytes(b))
        try:
            back = puio.load(bad)
        except puio.PuioError:
            outcomes["refused"] += 1
            continue
        for name in ("E", "A", "B", "R", "C", "offset"):
            assert np.array_equal(getattr(back, name), getattr(sys_, name)), f"{name} changed silently"
        outcomes["same"] += 1
    assert outcomes["refused"] > 200, outcomes
