"""cbla.experiments: argument checking and the benchmark's output format, on the real simulator."""
from __future__ import annotations

import argparse
import os
import re
from pathlib import Path

import pytest

from cbla import experiments

ROOT = Path(__file__).resolve().parents[2]
SIM = Path(os.environ.get("CBLA_BUILD_DIR", ROOT / "build" / "native")) / "cbla-sim"


def test_seed_range_parses_single_seeds_and_spans():
    assert experiments.seed_range("7") == range(7, 8)
    assert experiments.seed_range("3-5") == range(3, 6)
    for bad in ("x", "5-3", "-2", "1-x", ""):
        with pytest.raises(argparse.ArgumentTypeError):
            experiments.seed_range(bad)


def test_missing_simulator_is_a_clear_error(tmp_path, capsys):
    assert experiments.main(["--sim", str(tmp_path / "nope"), "--seeds", "1"]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.skipif(not SIM.exists(), reason=f"{SIM} not built")
def test_prints_one_share_per_observation(capsys):
    assert experiments.main(["--sim", str(SIM), "--seeds", "1-2", "--only", "exp1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split("=")[0] for line in lines]
    assert names == ["exp1_rise_seeds", "exp1_regions_seeds", "exp1_dimmest_best_seeds", "exp1_value_falls_seeds",
                     "exp1_mean_rise_pct"]
    for line in lines[:4]:
        assert re.fullmatch(r"exp1_\w+_seeds=[0-2]/2 seeds", line), line
