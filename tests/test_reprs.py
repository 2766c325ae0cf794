"""Reprs print sizes under the names of the attributes that hold them, and no arrays."""

from __future__ import annotations

import re

import numpy as np
import pytest

import puio


@pytest.fixture(scope="module")
def objects():
    paper = puio.examples.paper()
    obs = puio.design_observer(paper, decay=0.3, radius=30.0)
    col = puio.Column(41, 21, np.linspace(0.5, 1.0, 41), puio.ConstantVolatility(1.5))
    res = puio.simulate(paper, obs, t_end=1.0, dt=0.01, u=[0.0, 0.0], d=[0.0, 0.0], record_every=10)
    return {
        "DescriptorSystem": paper.vertex(0),
        "PolytopicSystem": paper,
        "MultilinearScheduler": paper.scheduler,
        "PIObserver": obs,
        "Column": col,
        "ReducedColumn": col.reduce(),
        "SimulationResult": res,
        "estimate": puio.estimate(obs, res.t, res.u, res.y),
    }


SIZES = {
    "DescriptorSystem": ["n_states", "n_inputs", "n_unknown_inputs", "n_outputs", "n_equations", "rank_E"],
    "PolytopicSystem": ["n_states", "n_inputs", "n_unknown_inputs", "n_outputs", "n_vertices"],
    "MultilinearScheduler": ["n_vertices", "n_variables"],
    "PIObserver": ["n_states", "n_inputs", "n_unknown_inputs", "n_outputs", "n_vertices"],
    "Column": ["trays", "feed_tray"],
    "ReducedColumn": ["trays"],
    "SimulationResult": ["n_samples"],
    "estimate": ["n_samples"],
}


@pytest.mark.parametrize("name", sorted(SIZES))
def test_repr_names_each_size_by_its_attribute(objects, name):
    obj = objects[name]
    text = repr(obj)
    assert text.startswith(type(obj).__name__ + "(") and "\n" not in text and "array(" not in text
    printed = dict(re.findall(r"\b(\w+)=(\d+)\b(?![.\d])", text))
    for size in SIZES[name]:
        assert int(printed[size]) == getattr(obj, size), (size, text)
    for key, value in printed.items():  # every integer printed is a real attribute with that value
        assert getattr(obj, key) == int(value), (key, text)


def test_values_that_are_not_sizes(objects):
    assert "decay=0.3," in repr(objects["PIObserver"]) and "radius=29.98" in repr(objects["PIObserver"])
    assert "holdup=[0.5, 0.5125, 0.525, ..., 0.9875, 1.0]" in repr(objects["Column"])
    assert "holdup=0.5," in repr(puio.Column(5, 3, 0.5, puio.ConstantVolatility(1.5)))
    assert "axes=[[0.9468, 1.3154], [1.5668, 1.9354]]" in repr(objects["MultilinearScheduler"])
    res, est = objects["SimulationResult"], objects["estimate"]
    assert "t=0..1, x=(11, 5), y=(11, 2)" in repr(res) and "weights=(11, 4)" in repr(res)
    assert "x=None" in repr(est) and "d=None" in repr(est) and "xhat=(11, 5)" in repr(est)
