"""The memory check before a dense allocation: a small request is not checked against the system
(reading it would cost more than the allocation), a large one is, and ``$PUIO_MAX_MEMORY`` applies
to both."""

import pytest

import puio
from puio._util import memory


def test_small_requests_skip_the_system_query_and_large_ones_are_refused(monkeypatch):
    asked = []

    def none_left():
        asked.append(1)
        return 0

    monkeypatch.delenv(memory.ENV_CAP, raising=False)
    monkeypatch.setattr(memory, "_system_available", none_left)
    memory.check_fits("a small matrix", memory.SMALL_BYTES, "")
    assert asked == []
    with pytest.raises(puio.errors.ArgumentError, match="a large matrix needs about"):
        memory.check_fits("a large matrix", memory.SMALL_BYTES + 1, "use less")
    assert asked == [1]
    monkeypatch.setattr(memory, "_system_available", lambda: 2**40)
    monkeypatch.setenv(memory.ENV_CAP, "1000")
    with pytest.raises(ValueError, match="a small matrix needs about"):
        memory.check_fits("a small matrix", 2000, "use less")
