"""The figures of real simulator runs (cbla.figures on cbla-sim run folders):
what a reader of the paper needs is on every figure."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import pytest
from PIL import Image
from test_cli_support import run_simulator, sim_binary

from cbla.figures import TENTACLE_ACTIONS, draw_run, load_steps, plot_run

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason="cbla-sim not built")


@pytest.fixture(scope="module")
def exp2(tmp_path_factory):
    run = tmp_path_factory.mktemp("exp2") / "run"
    run_simulator("exp2", run, 450)  # the person enters at 390 s
    return run


@pytest.fixture(scope="module")
def row4(tmp_path_factory):
    run = tmp_path_factory.mktemp("row4") / "run"
    run_simulator("row4", run, 60)
    return run


@pytest.fixture(scope="module")
def exp2_figures(exp2):
    data = load_steps(exp2)
    summary = json.loads((exp2 / "summary.json").read_text())
    keys = sorted(data, key=lambda k: (int(k[0]), k[1]))
    figs = dict(draw_run(data, keys, summary, [390.0]))
    yield figs, summary
    plt.close("all")


def test_every_title_says_scenario_seed_and_policy(exp2_figures):
    figs, summary = exp2_figures
    assert sorted(figs) == ["action_value", "actions", "fig13", "mean_error"]
    run = f"{summary['scenario']} · seed {summary['seed']} · policy {summary['policy']}"
    for name, fig in figs.items():
        assert run in fig.get_suptitle(), name
        assert fig.axes[-1].get_xlabel() == "time (s, simulated)", name


def test_every_mark_is_in_a_legend(exp2_figures):
    figs, _ = exp2_figures
    actions = figs["actions"].axes
    labels = [t.get_text() for t in actions[0].get_legend().get_texts()]
    assert {"action", "idle", "person enters"} <= set(labels), labels
    for name in ("mean_error", "action_value"):
        for ax in figs[name].axes:
            texts = [t.get_text() for t in ax.get_legend().get_texts()]
            assert "person enters" in texts and any(t.startswith("region") or "regions" in t for t in texts), texts


def test_tentacle_actions_are_named_and_the_error_axis_has_no_negative_ticks(exp2_figures):
    figs, _ = exp2_figures
    tentacle = figs["actions"].axes[1]
    assert [t.get_text() for t in tentacle.get_yticklabels()] == list(TENTACLE_ACTIONS)
    for ax in figs["mean_error"].axes:
        assert min(ax.get_yticks()) == 0.0
        assert ax.get_ylim()[0] == 0.0
    # Action values can be negative: their axis keeps both signs.
    assert min(figs["action_value"].axes[0].get_yticks()) < 0


def test_a_multi_board_run_gets_bounded_figures_per_board(row4, tmp_path):
    written = plot_run(row4, tmp_path / "figures")
    names = sorted(p.name for p in written)
    boards = [1, 2, 3, 4]
    want = sorted(f"{f}_board{b}.png" for b in boards for f in ("actions", "mean_error", "action_value", "fig13"))
    assert names == want
    for p in written:
        with Image.open(p) as im:
            assert im.height <= 1200, (p.name, im.size)  # one board's nodes, whatever the number of boards
            assert "row4 · seed 1 · policy cbla" in im.text["Title"]


def test_value_axes_carry_their_unit(exp2_figures):
    figs, _ = exp2_figures
    for name in ("mean_error", "action_value"):
        for ax in figs[name].axes:
            assert "(counts" in ax.get_ylabel(), (name, ax.get_ylabel())


def test_a_symlink_in_the_figures_folder_is_replaced_not_followed(exp2, tmp_path):
    out = tmp_path / "figures"
    out.mkdir()
    victim = tmp_path / "elsewhere.txt"
    victim.write_text("keep me")
    (out / "actions.png").symlink_to(victim)
    written = plot_run(exp2, out)
    assert victim.read_text() == "keep me"
    assert not (out / "actions.png").is_symlink()
    with Image.open(out / "actions.png") as im:
        assert im.format == "PNG"
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in written)  # no temporary left
