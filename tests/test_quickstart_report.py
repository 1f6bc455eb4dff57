"""The quickstart's report helpers: Wilson interval, lerobot-train log parsing, the plot."""

import cv2
import pytest

from lerobot_affordtraj.cli.quickstart import parse_losses, plot_results
from lerobot_affordtraj.plots import loss_curve, pyplot, success_bars
from lerobot_affordtraj.stats import wilson_interval


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(40, 50)
    assert lo == pytest.approx(0.6696, abs=1e-3) and hi == pytest.approx(0.8876, abs=1e-3)
    assert wilson_interval(0, 50)[0] == 0.0 and wilson_interval(50, 50)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_parse_losses_reads_lerobot_big_numbers():
    log = (
        "INFO 2026 ot_train.py:641 step:50 smpl:3K ep:1 epch:0.5 loss:2.153 grdn:5.2 lr:5e-06\n"
        "INFO 2026 ot_train.py:641 step:1K smpl:32K ep:9 epch:4.5 loss:0.0421 grdn:1.0\n"
    )
    assert parse_losses(log) == [(50, 2.153), (1000, 0.0421)]
    assert parse_losses(log, log_freq=50) == [(50, 2.153), (100, 0.0421)]


def test_plot_is_written_with_labelled_axes_and_interval(tmp_path):
    path = plot_results(
        [(50, 2.0), (100, 1.0), (150, 0.5)], [True, False, True], tmp_path / "p.png", "t", seeds=[10, 11, 12]
    )
    image = cv2.imread(str(path))
    assert image is not None and image.shape[1] == 13 * 120


def test_plot_helpers_label_axes_and_draw_the_wilson_whisker():
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2)
    loss_curve(a, [(50, 2.0), (100, 1.0)])
    success_bars(b, ["PushCube"], {"full": [(40, 50)]}, reference={"full": [100.0]})
    assert a.get_xlabel() == "training step" and "loss" in a.get_ylabel()
    assert b.get_ylabel() == "success rate (%)"
    (whisker,) = [c for c in b.collections if c.get_segments()]
    (segment,) = whisker.get_segments()
    lo, hi = wilson_interval(40, 50)
    assert segment[:, 1].min() == pytest.approx(100 * lo) and segment[:, 1].max() == pytest.approx(100 * hi)
    plt.close(fig)


def test_run_logged_throttles_a_child_tqdm_bar(tmp_path):
    """LeRobot's training bar writes one line per step into a pipe; run_logged keeps a log readable."""
    import sys

    from lerobot_affordtraj.benchmark import run_logged

    script = (
        "import logging, time\nfrom tqdm import tqdm, trange\n"
        "for _ in tqdm(range(300)):\n    time.sleep(0.002)\n"
        # LeRobot's rollout bar: leave=False and a set_postfix (a forced redraw) at every step
        "outer = trange(3, desc='Stepping through eval batches')\n"
        "for episode in outer:\n"
        "    bar = trange(100, desc='Running rollout with at most 100 steps', leave=False)\n"
        "    for i in bar:\n        bar.set_postfix({'running_success_rate': '0.0%'})\n"
        "    bar.close()\n"
        "    logging.warning('episode %d done', episode)\n"
    )
    log = run_logged([sys.executable, "-c", script], tmp_path / "child.log", echo=False)
    assert "300/300" in log and log.count("done") == 3
    assert len(log.splitlines()) < 12, log
    assert (tmp_path / "child.log").read_text() == log


def test_run_logged_writes_each_line_while_the_child_runs(tmp_path):
    """`tail -f` on a cell's train.log shows progress: a line is in the file before the child goes on
    (the child waits, up to 60 s, to read its own first line back; it fails if the log holds it back)."""
    import sys

    from lerobot_affordtraj.benchmark import run_logged

    log_path = tmp_path / "child.log"
    script = (
        "import sys, time, pathlib\n"
        "print('step:50 loss:1.0', flush=True)\n"
        f"log = pathlib.Path({str(log_path)!r})\n"
        "deadline = time.monotonic() + 60\n"
        "while 'step:50' not in (log.read_text() if log.exists() else ''):\n"
        "    if time.monotonic() > deadline:\n        sys.exit('the log still holds no line')\n"
        "    time.sleep(0.05)\n"
    )
    assert "step:50" in run_logged([sys.executable, "-c", script], log_path, echo=False)


def test_demo_writes_do_not_draw_datasets_map_bars():
    from datasets.utils import logging as ds_logging

    from lerobot_affordtraj.progress import quiet_dataset_writes

    assert ds_logging.is_progress_bar_enabled()
    with quiet_dataset_writes():
        assert not ds_logging.is_progress_bar_enabled()
    assert ds_logging.is_progress_bar_enabled()
