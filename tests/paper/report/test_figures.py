"""hrcsim.paper.report.figures: trajectories on normalised time."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hrcsim.paper.report import figures


def test_beliefs_held_between_decisions_on_normalised_time():
    traj = pd.DataFrame({"row": [0, 0, 0, 1, 1], "decision": [0, 1, 2, 0, 1], "t": [0, 50, 100, 20, 40],
                         "p_f": [0.7, 0.5, 0.3, 0.9, 0.8]})
    g = figures.step_on_grid(traj, np.array([200.0, 100.0]), ["p_f"], grid=np.array([0, 0.2, 0.25, 0.5, 0.9]))
    assert g["p_f"] == pytest.approx(np.array([[0.7, 0.7, 0.5, 0.3, 0.3], [0.9, 0.9, 0.9, 0.8, 0.8]]))


def test_layout_problems_name_a_title_cut_and_under_a_legend():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, _ = plt.subplots(2, 2, figsize=(6, 4))
    fig.suptitle("a title long enough to run past the legend at the top right of this figure " * 2)
    fig.legend(handles=[plt.Line2D([], [], label="robot")], loc="upper right")
    found = figures.layout_problems(fig)
    plt.close(fig)
    assert "figure title is cut by the figure's edge" in found and "figure title overlaps figure legend 0" in found

    fig, axes = figures._figure(2, 2, (6, 4))
    figures._title(fig, "the same title, wrapped to the figure, above the panels " * 2)
    fig.legend(handles=[plt.Line2D([], [], label="robot")], loc="outside lower center")
    assert figures.layout_problems(fig) == []
    plt.close(fig)
