"""Small things of the ``puio`` command line: defaults in the help, one-size scale runs."""

import json

import pytest

from puio import cli
from puio.studies.scale import ScaleRow, ScaleStudy


@pytest.mark.parametrize(
    ("command", "defaults"),
    [
        ("scale", ["[5, 11, 21, 41, 81, 161]", "100.0", "0.01", "auto", "puio-scale"]),
        ("reproduce", ["puio-reproduce", "0.01"]),
    ],
)
def test_help_shows_the_defaults(command, defaults, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main([command, "--help"])
    assert stop.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps long lines
    for value in defaults:
        assert f"(default: {value})" in text, f"`puio {command} --help` does not show the default {value}:\n{text}"


def _row(trays: int) -> ScaleRow:
    return ScaleRow(trays, trays - 3, 0.1, "riccati", 0.2, 0.01, 1.0, 10.0, 1e-3, 1e-3)


def test_table_says_why_there_is_no_exponent():
    table = ScaleStudy([_row(41)], {}, {}).table()
    assert not any(line.rstrip().endswith(":") for line in table.splitlines()), table
    assert "needs at least two sizes >= 41" in table.splitlines()[-1]
    two = ScaleStudy([_row(41), _row(81)], {"plant": 1.0}, {}).table()
    assert two.splitlines()[-1].endswith("plant 1.00")


def test_one_size_scale_run(tmp_path, capsys):
    assert cli.main(["scale", "--trays", "5", "--t-end", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "fitted exponents (cost" not in out
    assert "no fitted exponents: a fit of cost ~ N^k needs at least two sizes >= 41 trays" in out
    data = json.loads((tmp_path / "scale.json").read_text())
    assert [r["trays"] for r in data["rows"]] == [5] and data["exponents"] == {}
