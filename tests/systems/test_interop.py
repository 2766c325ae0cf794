"""Interop and persistence: state-space conversion (scipy, python-control), save/load, exports."""

from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.signal as sig

import puio


def ss_response(ss, omega):
    A, B, C, D = ss.A, ss.B, ss.C, ss.D
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D for w in omega])


OMEGA = np.logspace(-3, 2, 25)


@pytest.mark.parametrize("vertex", range(4))
def test_to_statespace_keeps_the_frequency_response(vertex):
    """The paper's vertices (index 1, regular): algebraic trays eliminated, same G(jw) to round-off."""
    sys_ = puio.examples.paper().vertex(vertex)
    ss = sys_.to_statespace()
    assert ss.A.shape == (3, 3) and ss.B.shape == (3, 4)  # rank E = 3 differential states; inputs [u; d]
    g_desc = sys_.frequency_response(OMEGA)
    g_ss = ss_response(ss, OMEGA)
    assert np.abs(g_desc - g_ss).max() <= 1e-9 * np.abs(g_desc).max()
    # scipy's own evaluation agrees too (an independent implementation of the same G)
    _, h = sig.freqresp(sig.StateSpace(ss.A, ss.B[:, :1], ss.C[:1], ss.D[:1, :1]), OMEGA)
    assert np.abs(h - g_desc[:, 0, 0]).max() <= 1e-9 * np.abs(g_desc).max()


def test_from_statespace_round_trip_scipy_and_control(rng):
    A = rng.normal(size=(4, 4)) - 3 * np.eye(4)
    B = rng.normal(size=(4, 3))
    C = rng.normal(size=(2, 4))
    for ss in (sig.StateSpace(A, B, C, np.zeros((2, 3))), sig.lti(A, B, C, np.zeros((2, 3)))):
        sys_ = puio.DescriptorSystem.from_statespace(ss, unknown_inputs=[2])
        assert np.array_equal(sys_.E, np.eye(4)) and np.array_equal(sys_.R[:, 0], B[:, 2])
        back = sys_.to_statespace()
        g0 = ss_response(sig.StateSpace(A, B, C, np.zeros((2, 3))), OMEGA)
        assert np.abs(ss_response(back, OMEGA) - g0).max() < 1e-9 * np.abs(g0).max()
    control = pytest.importorskip("control")
    cs = control.ss(A, B, C, np.zeros((2, 3)))
    sys_ = puio.DescriptorSystem.from_statespace(cs)
    back = sys_.to_statespace(library="control")
    g1 = np.array([back(1j * w) for w in OMEGA])
    g0 = np.array([cs(1j * w) for w in OMEGA])
    assert np.abs(g1 - g0).max() < 1e-9 * np.abs(g0).max()


def test_interop_refusals():
    with pytest.raises(puio.ModelError, match="D"):
        puio.DescriptorSystem.from_statespace(sig.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.5]]))
    with pytest.raises(puio.ModelError, match="discrete"):
        puio.DescriptorSystem.from_statespace(sig.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.1))
    with pytest.raises(puio.ArgumentError):
        puio.DescriptorSystem.from_statespace(object())
    index2 = puio.DescriptorSystem(np.diag([1.0, 0.0]), [[0, 1], [1, 0]], [[0], [-1]], np.zeros((2, 0)), [[1, 0]])
    with pytest.raises(puio.ModelError, match="index 1"):
        index2.to_statespace()
    with pytest.raises(puio.ModelError, match="affine"):
        puio.DescriptorSystem(np.eye(1), [[-1.0]], [[1.0]], [[0.0]], [[1.0]], offset=[1.0]).to_statespace()


@pytest.fixture(scope="module")
def designed():
    sys_ = puio.examples.paper()
    return sys_, puio.design_observer(sys_, decay=0.3, radius=30.0)


def test_save_load_round_trips_bit_exact(tmp_path, designed):
    sys_, obs = designed
    obs.save(tmp_path / "obs.npz")
    back = puio.load_observer(tmp_path / "obs.npz")
    for k in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "offset", "E", "C"):
        assert np.array_equal(getattr(back, k), getattr(obs, k)), k
    assert back.guarantees.decay == obs.guarantees.decay and back.requested == obs.requested
    kw = dict(t_end=5.0, dt=0.01, u=[0.01, 0.0], d=[0.0, 0.0], record_every=10)
    r0 = puio.simulate(sys_, obs, **kw)
    r1 = puio.simulate(sys_, back, **kw)
    assert np.array_equal(r0.xhat, r1.xhat)  # the loaded observer is the same observer
    sys_.save(tmp_path / "sys.npz")
    s2 = puio.load(tmp_path / "sys.npz")
    assert np.array_equal(s2.A, sys_.A) and s2.scheduler.signals == sys_.scheduler.signals
    assert np.array_equal(s2.weights(u=[0.1, -0.1]), sys_.weights(u=[0.1, -0.1]))
    v = sys_.vertex(1)
    v.save(tmp_path / "v.npz")
    assert np.array_equal(puio.load(tmp_path / "v.npz").A, v.A)
    r0.save(tmp_path / "res.npz")
    r2 = puio.load(tmp_path / "res.npz")
    assert np.array_equal(r2.xhat, r0.xhat) and r2.info["n_steps"] == r0.info["n_steps"]


def test_save_is_atomic_and_load_checks_the_format(tmp_path, designed, monkeypatch):
    _, obs = designed
    target = tmp_path / "obs.npz"
    obs.save(target)
    before = target.read_bytes()

    def broken(*a, **k):
        raise KeyboardInterrupt  # an interruption in the middle of writing

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(KeyboardInterrupt):
        obs.save(target)
    monkeypatch.undo()
    assert target.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["obs.npz"]  # and no temporary is left behind
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(puio.ArgumentError, match="not a puio-npz"):
        puio.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(puio.ArgumentError):
        puio.load(tmp_path / "junk.npz")
    with pytest.raises(puio.ArgumentError, match=".npz"):
        obs.save(tmp_path / "obs.txt")
    with pytest.raises(puio.ArgumentError, match="PIObserver"):
        puio.save(object(), tmp_path / "x.npz")
    os.makedirs(tmp_path / "d", exist_ok=True)
    puio.examples.paper().save(tmp_path / "d" / "s.npz")
    with pytest.raises(puio.ArgumentError, match="not a PIObserver"):
        puio.load_observer(tmp_path / "d" / "s.npz")


def test_to_xarray(designed):
    xr = pytest.importorskip("xarray")
    sys_, obs = designed
    res = puio.simulate(sys_, obs, t_end=1.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], record_every=10)
    ds = res.to_xarray()
    assert isinstance(ds, xr.Dataset) and ds["xhat"].dims == ("t", "state") and ds.sizes["t"] == 11
    assert np.array_equal(ds["dhat"].values, res.dhat)


V1 = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "v1")


def _stored(name):
    with np.load(os.path.join(V1, name), allow_pickle=False) as data:
        assert int(data["__version__"]) == 1
        return {k: data[k] for k in data.files}


def test_version_1_files_still_load():
    """tests/data/v1 was written by puio's format-1 writer, with the affine term stored as `k`."""
    assert puio.io.VERSION == 2
    raw = _stored("descriptor_v1.npz")
    sys1 = puio.load(os.path.join(V1, "descriptor_v1.npz"))
    assert isinstance(sys1, puio.DescriptorSystem)
    for name in ("E", "A", "B", "R", "C"):
        assert np.array_equal(getattr(sys1, name), raw[name]), name
    assert np.array_equal(sys1.offset, raw["k"]) and sys1.offset.tolist() == [0.25, -0.5]
    assert sys1.metadata["note"] == "version-1 fixture" and np.array_equal(sys1.metadata["x"], [0.1, 0.2])

    raw = _stored("polytopic_v1.npz")
    poly = puio.load(os.path.join(V1, "polytopic_v1.npz"))
    assert isinstance(poly, puio.PolytopicSystem) and poly.n_vertices == 4
    for name in ("E", "C", "A", "B", "R"):
        assert np.array_equal(getattr(poly, name), raw[name]), name
    assert np.array_equal(poly.offset, raw["k"]) and np.any(poly.offset != 0)
    assert np.array_equal(poly.scheduler.points, raw["sched_points"]) and poly.scheduler.signals == [("u", 0), ("u", 1)]

    raw = _stored("observer_v1.npz")
    obs = puio.load_observer(os.path.join(V1, "observer_v1.npz"))
    for name in ("U", "M", "N", "G", "L", "H", "Phi", "K", "P", "E", "C"):
        assert np.array_equal(getattr(obs, name), raw[name]), name
    assert np.array_equal(obs.offset, raw["k"]) and np.array_equal(obs.offset, poly.offset)
    assert obs.decay == float(raw["g_decay"]) and obs.scheduler.signals == poly.scheduler.signals

    raw = _stored("result_v1.npz")
    res = puio.load(os.path.join(V1, "result_v1.npz"))
    for name in ("t", "x", "y", "u", "d", "xhat", "dhat", "weights"):
        assert np.array_equal(getattr(res, name), raw[name]), name


def test_a_loaded_version_1_file_saves_as_version_2(tmp_path):
    poly = puio.load(os.path.join(V1, "polytopic_v1.npz"))
    poly.save(tmp_path / "p.npz")
    with np.load(tmp_path / "p.npz") as data:
        assert int(data["__version__"]) == 2 and "offset" in data.files and "k" not in data.files
        assert np.array_equal(data["offset"], poly.offset)
    assert np.array_equal(puio.load(tmp_path / "p.npz").offset, poly.offset)


def test_files_of_a_newer_version_or_unknown_kind_are_refused(tmp_path):
    head = {"__format__": np.array("puio-npz"), "__kind__": np.array("DescriptorSystem")}
    np.savez(tmp_path / "new.npz", **head, __version__=np.array(puio.io.VERSION + 1))
    with pytest.raises(puio.ArgumentError, match=r"format version 3, newer than this puio reads \(2\)"):
        puio.load(tmp_path / "new.npz")
    with pytest.raises(puio.ArgumentError, match="newer"):
        puio.load_observer(tmp_path / "new.npz")
    np.savez(tmp_path / "kind.npz", **{**head, "__kind__": np.array("Spaceship")}, __version__=np.array(2))
    with pytest.raises(puio.ArgumentError, match="unknown kind 'Spaceship'"):
        puio.load(tmp_path / "kind.npz")
    np.savez(tmp_path / "short.npz", **head, __version__=np.array(2), E=np.eye(2))
    with pytest.raises(puio.ArgumentError, match=r"DescriptorSystem file\): the array 'A' is missing"):
        puio.load(tmp_path / "short.npz")


def test_register_checks_its_arguments():
    with pytest.raises(puio.ArgumentError, match="`kind`"):
        puio.io.register("", dict, dict, dict)
    with pytest.raises(puio.ArgumentError, match="already registered for DescriptorSystem"):
        puio.io.register("DescriptorSystem", dict, dict, dict)
    with pytest.raises(puio.ArgumentError, match="`to_arrays`"):
        puio.io.register("Thing", dict, None, dict)
