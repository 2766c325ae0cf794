"""The state of ``puio serve`` on disk: a checkpoint and a store belong to one observer and to each
other (refused at the start and by ``--check``, which also refuses a corrupted checkpoint or store
and a missing store folder); a locked store is retried, a store failing for longer stops with
:class:`~puio.online.serve_store.StoreError`."""

from __future__ import annotations

import asyncio
import datetime as dt
import shutil
import sqlite3
import threading
import time

import numpy as np
import pytest
from serve_setup import SPEC, write_config

import puio
from puio.online.serve import check
from puio.online.serve_config import ConfigError, load_config
from puio.online.serve_engine import Engine
from puio.online.serve_store import Store, StoreError

URL = "opc.tcp://127.0.0.1:9/puio/plant/"  # never reached: what is checked here comes first


@pytest.fixture(scope="module")
def observers(tmp_path_factory):
    folder = tmp_path_factory.mktemp("state")
    a = folder / "a.npz"
    SPEC.design_observer().save(a)
    return a, None


def _run(cfg, n=6):
    """An engine on ``cfg`` given ``n`` samples, closed (checkpoint written)."""
    eng = Engine(cfg)
    origin = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    for k in range(n):
        eng.take(
            origin + dt.timedelta(minutes=0.5 * k), dict(zip(eng.plan.tags, [*SPEC.u0, 80.3, 84.9, 88.6], strict=True))
        )
    eng.checkpoint()
    eng.close()


def _check(cfg):
    return asyncio.run(check(cfg))


def test_checkpoint_of_another_observer_refused(tmp_path, observers):
    a, _ = observers
    cfg = load_config(write_config(tmp_path, URL, a))
    _run(cfg)
    # another observer file configured (here the same design with a byte appended: another file
    # than the one the store and checkpoint were made with, which is what the fingerprint sees)
    swapped = tmp_path / "observer2.npz"
    shutil.copy(a, swapped)
    with open(swapped, "ab") as f:
        f.write(b"\0")
    cfg2 = load_config(write_config(tmp_path, URL, swapped))
    for refuse in (lambda: Engine(cfg2, puio.load(a)), lambda: _check(cfg2)):
        with pytest.raises(ConfigError, match=r"made with another observer .* delete the checkpoint and the store"):
            refuse()


def test_checkpoint_without_its_store_refused(tmp_path, observers):
    a, _ = observers
    cfg = load_config(write_config(tmp_path, URL, a))
    _run(cfg)
    cfg.store.unlink()
    for p in cfg.store.parent.glob("*.sqlite-*"):
        p.unlink()
    with pytest.raises(ConfigError, match="exists but the store .* does not: the two must agree"):
        _check(cfg)
    with pytest.raises(ConfigError, match="the two must agree"):
        Engine(cfg)


@pytest.mark.parametrize("damage", ["empty", "truncated", "garbage"])
def test_check_refuses_a_damaged_checkpoint(tmp_path, observers, damage):
    a, _ = observers
    cfg = load_config(write_config(tmp_path, URL, a))
    _run(cfg)
    data = cfg.checkpoint.read_bytes()
    cfg.checkpoint.write_bytes({"empty": b"", "truncated": data[: len(data) // 2], "garbage": b"x" * 500}[damage])
    with pytest.raises(ConfigError, match=r"\[estimator\] checkpoint"):
        _check(cfg)


def test_check_refuses_a_corrupted_store_and_a_missing_folder(tmp_path, observers):
    a, _ = observers
    cfg = load_config(write_config(tmp_path, URL, a))
    cfg.store.write_bytes(b"SQLite format 3\0" + b"\x07" * 3000)
    with pytest.raises(ConfigError, match=r"serve.toml: \[estimator\] store: .* not a usable SQLite file"):
        _check(cfg)
    with pytest.raises(ConfigError, match=r"serve.toml: \[estimator\] store"):
        Engine(cfg)
    path = write_config(tmp_path, URL, a)
    path.write_text(path.read_text().replace("state/estimates.sqlite", "nostate/x.sqlite"))
    with pytest.raises(ConfigError, match=r"serve.toml: \[estimator\] store: folder .* does not exist"):
        _check(load_config(path))


class _E:
    dhat, dhat_std, xhat, xhat_std, flags = np.ones(2), None, np.zeros(3), None, 0


def test_locked_store_retried_then_failing_store_raises(tmp_path):
    path = tmp_path / "x.sqlite"
    s = Store(path, retry=10.0)
    stamp = dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc)
    other = sqlite3.connect(str(path), isolation_level=None, check_same_thread=False)
    other.execute("BEGIN EXCLUSIVE")  # a backup holding the file
    release = threading.Timer(1.5, lambda: other.execute("COMMIT"))
    release.start()
    t0 = time.monotonic()
    s.add(0.0, stamp, [1.0, 2.0], [3.0], 0, _E())  # waits for the lock, does not lose the sample
    assert time.monotonic() - t0 >= 1.0 and len(s.samples()) == 1
    release.join()
    s.retry = 0.3
    other.execute("BEGIN EXCLUSIVE")
    with pytest.raises(StoreError, match="storing a sample failed for"):
        s.add(0.5, stamp, [1.0, 2.0], [3.0], 0, _E())
    other.execute("COMMIT")
    assert len(s.samples()) == 1
    s.close()
    other.close()
