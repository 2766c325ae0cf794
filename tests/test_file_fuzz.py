"""A hidden-variant test of the file formats: one field of a saved observer (one entry of one array,
or one value of its JSON) edited at random; loading must refuse the file or give the same results
(the run's ``xhat``, ``dhat`` and flags) as the original. The same to 1e-7: load compares derived
quantities to about 1e-10 of their scale (float rounding of the designs), so an edit below that
can move the results by as little."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import puio

HOLDUPS = [0.073, 0.1, 0.69, 0.1, 189.4]
BOX = dict(u=[(1.10, 1.25), (1.62, 1.76)], d=[(1.0, 1.1), (0.5, 0.5)])
FUZZ = settings(
    max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def column():
    return puio.Column(5, 3, HOLDUPS, puio.ethanol_water())


@pytest.fixture(scope="module")
def saved(column, tmp_path_factory):
    out = {}
    nl = puio.design_observer(column.reduce(), region=puio.Region(**BOX), n_samples=40)
    pi = puio.design_observer(puio.examples.paper(), decay=0.3, radius=30.0)
    for name, obs in (("nl", nl), ("pi", pi)):
        path = tmp_path_factory.mktemp(name) / "o.npz"
        obs.save(path)
        with np.load(path, allow_pickle=False) as f:
            out[name] = (obs, {k: f[k] for k in f.files})
    return out


def _leaves(obj, path=()):
    """Every (path, value) of a JSON value's numbers, strings and booleans."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, (*path, i))
    else:
        yield path, obj


def _set(obj, path, value):
    for p in path[:-1]:
        obj = obj[p]
    obj[path[-1]] = value


def _edited_value(v, r):
    if isinstance(v, bool):
        return not v
    if isinstance(v, (int, float)):
        return [v + 1, v * (1 + 1e-6) + 1e-9, -v, 0, v * 2][r % 5]
    if isinstance(v, str):
        return ["points", "region", "riccati", "lmi", "temperature", "dynamic", ""][r % 7]
    return [0.5, "x", None][r % 3]


def _edit(arrays, choice, r, delta):
    """One field of ``arrays`` changed: an entry of a real array, or a leaf of a JSON array."""
    names = sorted(k for k in arrays if not k.startswith("__"))
    name = names[choice % len(names)]
    a = arrays[name]
    out = dict(arrays)
    if a.dtype.kind == "U" and a.ndim:  # strings (a scheduler's signals): one replaced
        b = a.copy()
        b.flat[r % b.size] = ["u:0", "u:1", "y:0", "y:1", "x"][r % 5]
        out[name] = b
        return out, f"{name}[{r % b.size}]"
    if a.dtype.kind == "U":
        doc = json.loads(str(a))
        leaves = list(_leaves(doc))
        if not leaves:
            return out, name
        path, v = leaves[r % len(leaves)]
        if not path:
            return out, name
        _set(doc, path, _edited_value(v, r))
        out[name] = np.array(json.dumps(doc))
        return out, f"{name}:{'/'.join(map(str, path))}"
    if a.size == 0:
        return out, name
    b = a.astype(float).copy()
    i = r % b.size
    b.flat[i] = b.flat[i] + delta * max(abs(b.flat[i]), 1e-3)
    out[name] = b
    return out, f"{name}[{i}]"


def _results(obs, column):
    if isinstance(obs, puio.NonlinearObserver):
        res = puio.simulate(column, obs, t_end=2.0, dt=0.01, u=[1.17, 1.69], d=[1.05, 0.5], check_step=True)
        return res.xhat, res.dhat, res.info["flags"]
    sys_ = puio.examples.paper()
    res = puio.simulate(sys_, obs, t_end=2.0, dt=0.01, u=[0.1, 0.0], d=[0.02, 0.0])
    return res.xhat, res.dhat


@pytest.mark.parametrize("kind", ["nl", "pi"])
@FUZZ
@given(
    choice=st.integers(0, 10_000),
    r=st.integers(0, 10_000),
    delta=st.sampled_from([1e-9, 1e-6, 1e-3, 0.1, -0.5, 3.0]),
)
def test_one_edited_field_is_refused_or_changes_nothing(saved, column, tmp_path, kind, choice, r, delta):
    obs, arrays = saved[kind]
    edited, where = _edit(arrays, choice, r, delta)
    path = tmp_path / "fuzz.npz"
    np.savez(path, **edited)
    try:
        back = puio.load(path)
    except puio.PuioError:
        return
    try:
        got = _results(back, column)
    except puio.PuioError:
        return  # refused when run (a checked dt, say): not a silent change
    for a, b in zip(got, _results(obs, column), strict=True):
        np.testing.assert_allclose(
            a, b, rtol=1e-7, atol=1e-9, err_msg=f"the edit of {where} loaded and changed the results"
        )
