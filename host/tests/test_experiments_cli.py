"""cbla.experiments: argument checking and the benchmark's output format, on the real simulator."""

from __future__ import annotations

import argparse
import json
import re

import pytest
from test_cli_support import BUILD_DIR, REPO, sim_binary

from cbla import experiments

SIM = sim_binary()
EXP2 = json.loads((REPO / "scenarios" / "exp2.json").read_text())


def test_seed_range_parses_single_seeds_and_spans():
    assert experiments.seed_range("7") == range(7, 8)
    assert experiments.seed_range("3-5") == range(3, 6)
    for bad in ("x", "5-3", "-2", "1-x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            experiments.seed_range(bad)


def test_missing_simulator_is_a_clear_error(tmp_path, capsys):
    assert experiments.main(["--build-dir", str(tmp_path / "nope"), "--seeds", "1"]) == 2
    assert "not built" in capsys.readouterr().err


def test_exp2_without_its_scenario_folder_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(experiments.SCENARIOS_ENV, raising=False)
    assert experiments.main(["--build-dir", str(BUILD_DIR), "--only", "exp2", "--seeds", "1"]) == 2
    assert "--scenarios DIR" in capsys.readouterr().err
    assert (
        experiments.main(
            ["--build-dir", str(BUILD_DIR), "--scenarios", str(tmp_path), "--only", "exp2", "--seeds", "1"]
        )
        == 2
    )
    assert "exp2.json" in capsys.readouterr().err


@pytest.mark.skipif(not SIM.exists(), reason=f"{SIM} not built")
def test_prints_both_policies_the_paired_difference_and_each_check(capsys):
    assert experiments.main(["--build-dir", str(BUILD_DIR), "--seeds", "1-3", "--only", "exp1", "-j", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for line in lines:
        assert re.fullmatch(r"[a-z0-9_]+=\S+( .*)?", line), line
    names = {line.split("=")[0] for line in lines}
    for obs in ("early_low_share", "rise", "autocorrelation", "late_error", "leaves"):
        assert {f"exp1_{obs}_cbla", f"exp1_{obs}_random", f"exp1_{obs}_diff"} <= names, obs
    diff = next(line for line in lines if line.startswith("exp1_rise_diff="))
    assert re.search(r"\(95% CI [+-][\d.e+-]+ \.\. [+-][\d.e+-]+, n=3\)", diff), diff
    checks = [line for line in lines if line.startswith("check_")]
    assert checks and all(re.fullmatch(r"check_\w+=(met|MISSED) \(target: .+\)", c) for c in checks), checks
    assert lines[-1].startswith("targets_met=")


def test_paired_interval_on_known_samples():
    # Differences 1, 2, 3: mean 2, sd 1, t(0.975, 2) = 4.303 -> half-width 2.484.
    p = experiments.paired([2.0, 4.0, 6.0], [1.0, 2.0, 3.0])
    assert p.diff == pytest.approx(2.0)
    assert p.hi - p.diff == pytest.approx(4.303 / 3**0.5, rel=1e-3)
    assert experiments.t_quantile_975(100) == pytest.approx(1.984, abs=1e-3)
    assert p.cbla == pytest.approx(4.0) and p.random == pytest.approx(2.0)
    with pytest.raises(ValueError):
        experiments.paired([1.0], [1.0, 2.0])


def test_lag1_autocorrelation_tells_runs_from_alternation():
    assert experiments.lag1_autocorrelation(([0] * 5 + [1] * 5) * 4) == pytest.approx(0.625)
    assert experiments.lag1_autocorrelation([0, 1] * 10) < -0.9


def test_exp2_variants_move_the_entry_and_the_person(tmp_path):
    vs = {v.name: v for v in experiments.exp2_variants(EXP2)}
    at1m = json.loads(experiments.write_exp2_variant(vs["exp2_at100cm"], EXP2, tmp_path).read_text())
    occ = at1m["occupants"][0]
    x, y = occ["waypoints"][0][1:]
    assert (x**2 + y**2) ** 0.5 - occ["radius_m"] == pytest.approx(1.0)
    half = json.loads(experiments.write_exp2_variant(vs["exp2_phase50"], EXP2, tmp_path).read_text())
    assert half["occupants"][0]["enter_s"] % experiments.TENTACLE_PERIOD_S == pytest.approx(6.25)
