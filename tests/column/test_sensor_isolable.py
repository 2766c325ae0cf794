"""sensor_layout(..., isolable=True): a bank on the returned layout isolates every single sensor fault
(checked by puio.diagnosability on the designed bank, an independent computation), the search finds
the best isolable layout a brute-force search over every layout finds, and a size that no layout can
serve is refused."""

import itertools

import numpy as np
import pytest
from scipy import stats

import puio
from puio.column import sensors as S
from puio.column.isolability import isolation_table
from puio.errors import ArgumentError, DesignError

COL = puio.Column(11, 6, 0.5, puio.ethanol_water())
U0, D0 = [2.7, 3.2], [1.0, 0.5]
SD, H = 0.05, 0.5


def brute_isolable(G, trays, cols, bias=0.5, window=10, alpha=1e-3, power=0.5):
    """Every bias detected by the full observer and by every member keeping the sensor: the residual
    of a least-squares fit by the unknowns' gain, noncentral chi-square (written out here anew)."""
    t = list(trays)
    for drop in [None, *range(len(t))]:
        keep = [k for k in range(len(t)) if k != drop]
        A = G[[t[k] - 1 for k in keep]][:, cols] / SD
        thr = stats.chi2.ppf(1 - alpha, len(keep))
        for i in range(len(keep)):
            b = np.zeros(len(keep))
            b[i] = bias / SD
            r = b - A @ np.linalg.lstsq(A, b, rcond=None)[0]
            if stats.ncx2.sf(thr, len(keep), window * float(r @ r) + 1e-300) <= power:
                return False
    return True


def robust(G, t, unknown):
    """The criterion's worst case over losing one sensor."""
    return min(S.layout_score(G, D0, [s for s in t if s != x], unknown=unknown, noise=SD) for x in t)


def brute_best(G, n, unknown):
    """The best isolable layout of every layout of ``n`` sensors on which the unknowns stay estimable."""
    cols = [("F", "zF").index(u) for u in unknown]
    tiny = 1e-12 * np.abs(G[:, cols] / SD).max()
    ok = [(robust(G, t, unknown), t) for t in itertools.combinations(range(1, 12), n) if brute_isolable(G, t, cols)]
    ok = [(r, t) for r, t in ok if r > tiny]
    return max(ok) if ok else None


@pytest.mark.parametrize("n", [4, 5])
def test_the_search_finds_the_best_isolable_layout_of_a_brute_force_search(monkeypatch, n):
    unknown = ("zF",)
    monkeypatch.setattr(S, "EXHAUSTIVE", 0)  # the greedy search and its swaps, not the exhaustive one
    lay = puio.sensor_layout(COL, U0, D0, n_sensors=n, output="temperature", noise=SD, isolable=True, unknown=unknown)
    G = puio.steady_state_gain(COL, U0, D0, output="temperature")
    best = brute_best(G, n, unknown)
    assert best is not None
    assert brute_isolable(G, lay.trays, [1]), lay
    assert robust(G, lay.trays, unknown) >= best[0] * (1 - 1e-9), (lay, best)
    assert lay.isolable and lay.tolerate_loss and lay.isolation > 0.5


def test_every_sensor_fault_is_isolable_on_the_layout_by_diagnosability():
    lay = puio.sensor_layout(
        COL, U0, D0, n_sensors=4, output="temperature", noise=SD, criterion="information", unknown=("zF",),
        isolable=True,
    )  # fmt: skip
    region = puio.Region(u=[(2.7, 2.7), (3.2, 3.2)], d=[(0.95, 1.05), (0.45, 0.55)])
    bank = puio.ObserverBank.design(
        COL, region=region, measured=lay.trays, output="temperature", noise=SD, sample_time=H,
        process=(1e-8, 1e-5, 1e-7), n_samples=0, unknown_inputs=("zF",),
    )  # fmt: skip
    table = puio.diagnosability(bank)
    p = len(lay.trays)
    assert table.isolable[:p].all(), str(table)
    # the steady-state figures the search used are those of the designed bank's test
    mine = isolation_table(puio.steady_state_gain(COL, U0, D0, output="temperature"), lay.trays, [1], noise=SD)
    assert (np.nanmin(mine, axis=1) > 0.5).all()


def test_a_size_no_layout_can_serve_is_refused(monkeypatch):
    # F and zF from five of the eleven trays: no layout isolates every fault and keeps both estimable
    # without any one sensor (the brute-force search finds none); the search says so
    G = puio.steady_state_gain(COL, U0, D0, output="temperature")
    assert brute_best(G, 5, ("F", "zF")) is None
    monkeypatch.setattr(S, "EXHAUSTIVE", 0)
    with pytest.raises(DesignError, match="isolable"):
        puio.sensor_layout(COL, U0, D0, n_sensors=5, output="temperature", noise=SD, isolable=True)
    monkeypatch.undo()
    with pytest.raises(ArgumentError, match="n_sensors"):  # a member needs a reading left over
        puio.sensor_layout(COL, U0, D0, n_sensors=3, output="temperature", noise=SD, isolable=True)
    with pytest.raises(DesignError, match="isolable"):  # a bias of 0.01 degC hides in 0.05 degC noise
        puio.sensor_layout(COL, U0, D0, n_sensors=4, output="temperature", noise=SD, isolable=True, bias=0.01)
    with pytest.raises(ArgumentError, match="false_alarm"):
        puio.sensor_layout(COL, U0, D0, n_sensors=4, output="temperature", noise=SD, isolable=True, false_alarm=1.5)
