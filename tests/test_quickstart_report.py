"""The quickstart's report helpers: Wilson interval, lerobot-train log parsing, the plot."""

import cv2
import pytest

from lerobot_affordtraj.cli.quickstart import parse_losses, plot_results, wilson_interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(40, 50)
    assert lo == pytest.approx(0.6696, abs=1e-3) and hi == pytest.approx(0.8876, abs=1e-3)
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_parse_losses_reads_lerobot_big_numbers():
    log = ("INFO 2026 ot_train.py:641 step:50 smpl:3K ep:1 epch:0.5 loss:2.153 grdn:5.2 lr:5e-06\n"
           "INFO 2026 ot_train.py:641 step:1K smpl:32K ep:9 epch:4.5 loss:0.0421 grdn:1.0\n")
    assert parse_losses(log) == [(50, 2.153), (1000, 0.0421)]
    assert parse_losses(log, log_freq=50) == [(50, 2.153), (100, 0.0421)]


def test_plot_is_written(tmp_path):
    path = plot_results([(50, 2.0), (100, 1.0), (150, 0.5)], [True, False, True], tmp_path / "p.png", "t")
    image = cv2.imread(str(path))
    assert image is not None and image.shape[1] == 960
