"""Files that cannot lie: every stored quantity of an observer that follows from the rest of its file
is derived again on loading (an edited one is refused), what cannot be derived is checked by
``load(..., verify=True)`` (the design re-run) and by HMAC signing, and load's work is bounded."""

import json
import time

import numpy as np
import pytest

import puio
from puio.errors import ArgumentError

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)])
KEY = b"0123456789abcdef-a-test-key"


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


@pytest.fixture(scope="module")
def nl(column):
    return puio.design_observer(column.reduce(), region=puio.Region(**BOX), n_samples=60)


@pytest.fixture(scope="module")
def dyn(column):
    """Temperature sensors on trays 2 and 4 of the full column: the dynamic formulation, M = 0."""
    return puio.design_observer(column, region=puio.Region(**BOX), measured=[2, 4], output="temperature", n_samples=30)


@pytest.fixture(scope="module")
def pi():
    return puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)


def _arrays(obs, tmp_path, name="o.npz"):
    path = tmp_path / name
    obs.save(path)
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _write(tmp_path, arrays, name="edited.npz"):
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


def _spec_edit(arrays, change):
    spec = json.loads(str(arrays["spec"]))
    change(spec)
    return {**arrays, "spec": np.array(json.dumps(spec))}


def _refused(path, match="altered|not|refused|more than|must be"):
    with pytest.raises(ArgumentError, match=match) as info:
        puio.load(path)
    return str(info.value)


def _run(obs, column):
    return puio.simulate(column, obs, t_end=3.0, dt=0.01, u=[1.17, 1.69], d=[1.05, 0.5], check_step=False)


# --- the nonlinear observer ------------------------------------------------------------------------
def test_a_file_that_is_not_edited_loads_and_gives_the_same_run(nl, column, tmp_path):
    back = puio.load(_write(tmp_path, _arrays(nl, tmp_path)))
    np.testing.assert_array_equal(_run(back, column).dhat, _run(nl, column).dhat)


def test_d_bounds_moved_away_from_the_region_are_refused(nl, tmp_path):
    a = _arrays(nl, tmp_path)
    msg = _refused(_write(tmp_path, {**a, "d_bounds": np.array([[1.2, 1.3], [0.6, 0.7]])}), "d_bounds")
    assert "region" in msg
    # narrower but still around the region's d: refused as well (not the range the design gives)
    narrow = a["d_bounds"].copy()
    narrow[0, 1] = 1.12
    _refused(_write(tmp_path, {**a, "d_bounds": narrow}), "d_bounds")


@pytest.mark.parametrize(
    "change",
    [
        lambda s: s["column"]["vle"].__setitem__("van_laar", [1.5, 0.8]),
        lambda s: s["column"]["vle"].__setitem__("pressure", 800.0),
        lambda s: s["column"]["vle"].__setitem__("pressure", 700.0),
        lambda s: s["column"].__setitem__("holdup", [0.08, 0.1, 0.69, 0.1, 189.4]),
    ],
    ids=["van-laar", "pressure-800", "pressure-700", "holdup"],
)
def test_model_constants_edited_in_the_spec_are_refused(nl, tmp_path, change):
    _refused(_write(tmp_path, _spec_edit(_arrays(nl, tmp_path), change)))


@pytest.mark.parametrize("trays", [[3, 4], [1, 4], [2, 5]])
def test_the_sensor_map_of_an_observer_with_M_zero_is_derived_again(dyn, tmp_path, trays):
    a = _arrays(dyn, tmp_path)
    assert dyn.formulation == "dynamic" and np.all(dyn.M == 0)
    C = np.zeros_like(a["C"])
    C[[0, 1], [t - 1 for t in trays]] = 1.0
    _refused(_write(tmp_path, {**a, "C": C}), "C")


def test_the_measured_trays_of_the_design_edited_alone_are_refused(dyn, tmp_path):
    a = _arrays(dyn, tmp_path)
    _refused(_write(tmp_path, _spec_edit(a, lambda s: s["requested"].__setitem__("measured", [3, 4]))))


@pytest.mark.parametrize("how", ["reversed", "shifted"])
def test_scheduler_points_reversed_or_shifted_are_refused(nl, tmp_path, how):
    def change(s):
        pts = np.array(
            s["scheduler"]["points"]["__ndarray__"]
            if isinstance(s["scheduler"]["points"], dict)
            else s["scheduler"]["points"]
        )
        pts = pts[::-1] if how == "reversed" else pts + 0.002
        s["scheduler"]["points"] = pts.tolist()

    _refused(_write(tmp_path, _spec_edit(_arrays(nl, tmp_path), change)), "schedule")


@pytest.mark.parametrize(
    "change",
    [
        lambda s: s["guarantees"].__setitem__("certified", "region"),
        lambda s: s["guarantees"].__setitem__("radius", 0.0),
        lambda s: s["guarantees"].__setitem__("decay", 0.001),
        lambda s: s["guarantees"].__setitem__("n_design_points", 81),
        lambda s: s.__setitem__("formulation", "dynamic"),
        lambda s: s["region"].__setitem__("u", [[1.1, 1.3], [1.62, 1.76]]),
        lambda s: s["region"].__setitem__("margin", 0.05),
        lambda s: s.__setitem__("design_time", float("inf")),
    ],
    ids=["certified", "radius", "decay", "n-points", "formulation", "region-u", "region-margin", "design-time"],
)
def test_guarantees_and_region_rewritten_are_refused(nl, tmp_path, change):
    _refused(_write(tmp_path, _spec_edit(_arrays(nl, tmp_path), change)))


def test_a_design_time_of_1e400_is_refused(nl, tmp_path):
    a = _arrays(nl, tmp_path)
    text = str(a["spec"]).replace(
        f'"design_time": {json.loads(str(a["spec"]))["design_time"]!r}', '"design_time": 1e400'
    )
    assert "1e400" in text
    _refused(_write(tmp_path, {**a, "spec": np.array(text)}), "design_time")


@pytest.mark.parametrize("what", ["empty", "nan", "shifted"])
def test_the_sampled_decay_is_computed_again(nl, tmp_path, what):
    a = _arrays(nl, tmp_path)
    s = a["sampled_decay"]
    bad = {"empty": s[:0], "nan": np.full_like(s, np.nan), "shifted": s + 1e-6}[what]
    _refused(_write(tmp_path, {**a, "sampled_decay": bad}), "sampled decay|not finite|finite")


def test_P_replaced_by_the_identity_is_refused(nl, tmp_path):
    a = _arrays(nl, tmp_path)
    _refused(_write(tmp_path, {**a, "P": np.eye(a["P"].shape[0])}), "P")


def test_gains_from_another_design_with_their_norm_patched_are_refused(nl, column, tmp_path):
    other = puio.design_observer(column.reduce(), region=puio.Region(**BOX), n_samples=60, decay=0.01)
    a, b = _arrays(nl, tmp_path), _arrays(other, tmp_path, "other.npz")
    forged = _spec_edit(
        {**a, "K": b["K"], "Phi": b["Phi"]}, lambda s: s["guarantees"].update(gain_norm=other.guarantees.gain_norm)
    )
    _refused(_write(tmp_path, forged))


def test_a_2000_tray_spec_is_refused_at_once(nl, tmp_path):
    a = _spec_edit(_arrays(nl, tmp_path), lambda s: s["column"].update(trays=2000, holdup=[0.5] * 2000, feed_tray=1000))
    t0 = time.perf_counter()
    _refused(_write(tmp_path, a), "trays")
    assert time.perf_counter() - t0 < 30  # a bound on the damage, not a speed test: it used to take > 10 min


def test_a_spec_whose_grid_would_cost_too_much_is_refused_before_computing(nl, tmp_path):
    a = _spec_edit(_arrays(nl, tmp_path), lambda s: s["region"].update(grid=50))
    _refused(_write(tmp_path, a), "grid")


def test_verify_re_runs_the_design(nl, column, tmp_path):
    path = _write(tmp_path, _arrays(nl, tmp_path))
    back = puio.load(path, verify=True)
    np.testing.assert_array_equal(back.K, nl.K)
    # a design argument rewritten (a decay asked that the stored gains were not designed for): only
    # the re-run can tell, as the gains certify it
    a = _spec_edit(_arrays(nl, tmp_path), lambda s: s["requested"].update(noise=2e-3))
    p2 = _write(tmp_path, a, "noise.npz")
    puio.load(p2)  # consistent with itself
    with pytest.raises(ArgumentError, match="verify"):
        puio.load(p2, verify=True)


# --- the PI observer -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["G", "L", "offset", "K", "N", "H", "Phi"])
def test_pi_matrices_are_checked_against_their_defining_equations(pi, tmp_path, name):
    a = _arrays(pi, tmp_path)
    bad = a[name].copy()
    bad.flat[0] += 0.01
    _refused(_write(tmp_path, {**a, name: bad}))


@pytest.mark.parametrize("name", ["g_spectral_abscissa", "g_max_modulus", "g_gain_norm", "g_noise_gain"])
def test_pi_per_vertex_guarantees_that_lie_are_refused(pi, tmp_path, name):
    a = _arrays(pi, tmp_path)
    _refused(_write(tmp_path, {**a, name: a[name] + 0.01}), "stored")


def test_pi_offset_edited_gives_what_it_would_have_given_or_is_refused(pi, tmp_path):
    a = _arrays(pi, tmp_path)
    _refused(_write(tmp_path, {**a, "offset": a["offset"] + 0.01}))
    _refused(_write(tmp_path, {**a, "model_A": a["model_A"] * 1.001}))


def test_pi_verify_refuses_gains_of_another_design(pi, tmp_path):
    path = _write(tmp_path, _arrays(pi, tmp_path))
    np.testing.assert_array_equal(puio.load(path, verify=True).K, pi.K)
    a = _spec_edit_requested(_arrays(pi, tmp_path), decay=0.25)
    p2 = _write(tmp_path, a, "forged.npz")
    puio.load(p2)
    with pytest.raises(ArgumentError, match="verify"):
        puio.load(p2, verify=True)


def _spec_edit_requested(arrays, **kw):
    req = json.loads(str(arrays["requested"]))
    req.update(kw)
    return {**arrays, "requested": np.array(json.dumps(req))}


def test_pi_files_of_version_1_still_load_but_cannot_be_verified():
    from pathlib import Path

    path = Path(__file__).parent / "data" / "v1" / "observer_v1.npz"
    obs = puio.load(path)
    assert obs.design_model is None
    with pytest.raises(ArgumentError, match="design model"):
        puio.load(path, verify=True)


# --- signing ---------------------------------------------------------------------------------------
def test_a_signed_file_loads_with_its_key_and_any_change_is_refused(nl, pi, tmp_path):
    for obs in (nl, pi):
        path = tmp_path / "signed.npz"
        obs.save(path, key=KEY)
        assert puio.load(path, key=KEY).decay == obs.decay
        assert puio.load(path).decay == obs.decay  # without the key it is checked as any file
        with np.load(path, allow_pickle=False) as f:
            a = {k: f[k] for k in f.files}
        assert all(KEY.decode() not in str(v) for v in a.values())  # the key is not stored
        with pytest.raises(ArgumentError, match="signature does not match"):
            puio.load(path, key=KEY + b"x")
        # a consistent edit (the design time, which nothing derives) passes load, not the signature
        for name in a:
            if a[name].dtype.kind == "f" and a[name].size:
                b = dict(a)
                b[name] = a[name] + 1.0
                bad = _write(tmp_path, b, "bad.npz")
                with pytest.raises(ArgumentError, match="signature"):
                    puio.load(bad, key=KEY)
                break
    unsigned = tmp_path / "plain.npz"
    pi.save(unsigned)
    with pytest.raises(ArgumentError, match="not signed"):
        puio.load(unsigned, key=KEY)


@pytest.mark.parametrize("key", [b"short", 12, ""])
def test_bad_keys_are_refused(pi, tmp_path, key):
    with pytest.raises(ArgumentError, match="key"):
        pi.save(tmp_path / "k.npz", key=key)


def test_signing_is_hmac_sha256_of_the_arrays(pi, tmp_path):
    """The tag, recomputed independently with hmac over the same canonical bytes."""
    import hashlib
    import hmac

    path = tmp_path / "s.npz"
    puio.save(pi, path, key=KEY)
    with np.load(path, allow_pickle=False) as f:
        a = {k: f[k] for k in f.files}
    mac = hmac.new(KEY, digestmod=hashlib.sha256)
    for name in sorted(k for k in a if k != "__hmac__"):
        for part in (name.encode(), a[name].dtype.str.encode(), repr(a[name].shape).encode(), a[name].tobytes()):
            mac.update(len(part).to_bytes(8, "little") + part)
    assert str(a["__hmac__"]) == mac.hexdigest()
