"""The figures say what their colours mean, and the grid heat map's title fits the figure."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np

from lerobot_particle.evaluation.report import heatmap
from lerobot_particle.policy.validation import plot_generated_vs_truth, trajectory_figure

LONG_TITLE = "particle on franka: success per configuration (original cup, original bottle, default appearance)"


def _track(rng):
    return np.cumsum(rng.normal(0, 0.01, (100, 25, 3)), axis=0)


def test_validation_figure_has_a_time_colour_bar_and_a_legend(rng):
    pred, truth, cup = _track(rng), _track(rng), rng.normal(0, 0.03, (25, 3))
    fig = trajectory_figure(pred, truth, cup, title="sample 3 (pour, selected_corrected)")
    try:
        labels = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
        assert labels == ["centroid path of the moving object", "target cloud (cup frame, t = 0)"]
        bars = [ax for ax in fig.axes if ax.get_ylabel().startswith("time step t")]
        assert len(bars) == 1 and bars[0].get_ylim() == (0.0, 99.0)
        assert [ax.get_title() for ax in fig.axes[:2]] == ["generated", "ground truth"]
    finally:
        plt.close(fig)


def test_validation_png_is_written(rng, tmp_path):
    path = plot_generated_vs_truth(_track(rng), _track(rng), rng.normal(0, 0.03, (25, 3)), tmp_path / "a" / "s.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_heatmap_title_is_not_cut_off(tmp_path):
    trials = [{"configuration": "A1->C1", "seed": 0, "outcome": "perfect"},
              {"configuration": "B2->A1", "seed": 0, "outcome": "fail"},
              {"configuration": "C2->A2", "seed": 0, "outcome": "infeasible"}]
    heatmap(trials, tmp_path / "heatmap.png", title=LONG_TITLE)
    image = mpimg.imread(tmp_path / "heatmap.png")[..., :3]
    dark = image[: int(0.15 * image.shape[0])].min(axis=2) < 0.5  # the title band
    assert dark.any(), "no title drawn"
    assert not dark[:, :4].any() and not dark[:, -4:].any(), "the title runs off the figure's edges"
