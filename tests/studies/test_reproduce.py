"""`puio reproduce` and the CLI: the figures and metrics of the paper's section IV."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from puio import cli


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep")
    victim = tmp_path_factory.mktemp("victim") / "precious.txt"
    victim.write_text("precious")
    (out / "metrics.json").symlink_to(victim)  # a planted link must not be written through
    assert cli.main(["reproduce", "--out", str(out), "--quiet"]) == 0
    assert victim.read_text() == "precious" and not (out / "metrics.json").is_symlink()
    return out, json.loads((out / "metrics.json").read_text())


def test_reproduce_leaves_no_temporary_file(reproduced):
    out, _ = reproduced
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


def test_reproduce_writes_every_figure(reproduced):
    out, m = reproduced
    assert sorted(m["figures"]) == ["fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9"]
    assert sorted(m["figure_sources"]) == sorted(m["figures"])
    for fig in ("fig3", "fig4", "fig5", "fig6"):  # the paper's figures on its nonlinear column
        assert m["figure_sources"][fig]["plant"] == "paper_column (nonlinear)"
    for name in m["figures"].values():
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_reproduce_metrics_are_recomputed_and_honest(reproduced):
    _, m = reproduced
    paper = m["paper_lpv"]
    assert paper["observer"]["certified_decay"] >= 0.2
    assert paper["observer"]["certified_radius"] <= 30.0
    assert paper["observer"]["max_real_part"] <= -0.2
    est = paper["estimation"]
    # Measured: state RMS 3.6e-4 after 30 min, unknown input within 5% of the pulse 12.6 min after each edge.
    assert est["state_rms_after_transient"] < 1e-3
    assert est["unknown_input_settling_after_rise"] is not None and est["unknown_input_settling_after_rise"] < 20
    assert est["unknown_input_settling_after_fall"] < 20
    ol = m["paper_column_open_loop"]
    # the K-value form of the paper column reproduces the printed vertices (measured: A 0.0127, B 0.0044)
    assert len(ol["kvalue_form_vs_printed_vertices"]) == 4
    for v in ol["kvalue_form_vs_printed_vertices"]:
        assert v["A"] <= 0.05 and v["B"] <= 0.01 and v["R"] <= 0.01
    assert min(ol["jacobian_vs_printed_A"]) > 1.0  # they are not Jacobians
    # Measured: reduced RMS 4.7e-5; the paper's LPV model RMS 0.128, puio's (corner Jacobians) 0.176
    assert ol["rms"]["reduced"] < 1e-3 and ol["rms"]["paper_lpv"] > 0.05 and ol["rms"]["own_lpv"] > 0.05
    pc = m["paper_column_observers"]
    # on its nonlinear column the paper's LPV observer explains the model error as feed flow
    # (measured |F - Fhat| up to 4.42 kmol/min); the nonlinear observer meets the pulse (0.0037)
    lpv_true = pc["paper_lpv_observer"]["estimation"]["true_errors"]
    nl_true = pc["nonlinear_observer"]["estimation"]["true_errors"]
    assert lpv_true["max_abs_dhat_minus_d_outside_pulse_edges"][0] > 1.0
    assert nl_true["max_abs_dhat_minus_d_outside_pulse_edges"][0] < 0.008
    assert nl_true["max_abs_x_minus_xhat_after_startup"] < 0.01 < lpv_true["max_abs_x_minus_xhat_after_startup"]
    assert pc["noise_aware_lpv_observer"]["design"]["max_gain_norm"] <= 20.0
    assert "falls short" in m["closing_note"]
    obs = m["own_column_observer"]
    assert obs["observer"]["certified_decay"] >= 0.04
    # Measured at the grid centre: state RMS 1.2e-3 after 30 min, estimate back within 5% 44 min after the fall.
    assert obs["held_at_grid_centre"]["estimation"]["state_rms_after_transient"] < 5e-3
    # the LPV observer's true feed-flow error with the operating point moving (measured: 1.955)
    lpv_errors = obs["operating_point_changes"]["estimation"]["unknown_input_errors"]
    assert lpv_errors["max_outside_edges"][0] > 0.5
    # the nonlinear observer on the same nonlinear plant and scenario (Fig. 8) meets the accuracy it is
    # built for: |F - Fhat| <= 0.008 (10 % of the pulse) after 30 min outside the 15 minutes after each
    # edge (measured: 0.0024)
    nl = m["own_column_nonlinear_observer"]
    errors = nl["estimation"]["unknown_input_errors"]
    assert errors["max_outside_edges"][0] <= 0.008 and errors["max_10_to_15_min_after_edges"][0] <= 0.008
    assert errors["max_outside_edges"][1] < 0.005  # zF
    assert nl["certified"]["decay"] > 0 and 0 < nl["certified"]["sampled_stable_fraction"] <= 1
    assert m["total_run_time_s"] > 0


def test_help_explains_every_command():
    run = subprocess.run([sys.executable, "-m", "puio.cli", "--help"], capture_output=True, text=True, check=True)
    assert "reproduce" in run.stdout
    run = subprocess.run(
        [sys.executable, "-m", "puio.cli", "reproduce", "--help"], capture_output=True, text=True, check=True
    )
    assert "--out" in run.stdout and "metrics.json" in run.stdout


def test_bad_cli_arguments_exit_nonzero(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "puio.cli", "reproduce", "--dt", "-1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "dt" in run.stderr


def test_scale_command_writes_table_plot_and_json(tmp_path, capsys):
    argv = ["scale", "--trays", "5", "11", "41", "81", "--t-end", "20", "--sensors", "all", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "fitted exponents" in out
    data = json.loads((tmp_path / "scale.json").read_text())
    rows = {r["trays"]: r for r in data["rows"]}
    assert sorted(rows) == [5, 11, 41, 81]
    assert rows[5]["design_method"] == "lmi" and rows[81]["design_method"] == "riccati"
    for r in rows.values():
        assert r["certified_decay"] >= 0.002
        assert r["loop_time_per_step_us"] > 0 and r["plant_time_per_step_us"] > 0  # timings: measured, not compared
        assert r["error_rms"] < 0.02  # from an initial error of 0.01 on every tray, with model mismatch
    assert (tmp_path / "scale.png").read_bytes()[:4] == b"\x89PNG"
    assert "plant" in data["exponents"]


def test_scale_with_four_sensors_uses_the_nonlinear_observer(tmp_path, capsys):
    argv = ["scale", "--trays", "11", "41", "--t-end", "20", "--formulation", "compartment", "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    data = json.loads((tmp_path / "scale.json").read_text())
    assert data["settings"]["sensors"] == 4 and data["settings"]["formulation"] == "compartment"
    for r in data["rows"]:
        assert r["measurements"] == 4 and r["design_method"] == "nonlinear", r
        assert r["error_rms"] < 0.01  # from a 2 % error of F-hat, on the nonlinear column
    assert cli.main(["scale", "--sensors", "x", "--out", str(tmp_path)]) == 2
