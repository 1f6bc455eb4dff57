"""Progress bars that stay readable in log files: the usual tqdm bar on a terminal; off a terminal (a log,
CI, a background run) one line at most every 30 s instead of one per update."""

import sys
from contextlib import contextmanager

from tqdm import tqdm

#: Seconds between progress lines when stderr is not a terminal.
LOG_INTERVAL_S = 30.0


def progress(iterable=None, **kwargs) -> tqdm:
    """`tqdm(iterable, **kwargs)`, throttled to one line every `LOG_INTERVAL_S` when stderr is not a TTY."""
    if not sys.stderr.isatty():
        kwargs.setdefault("mininterval", LOG_INTERVAL_S)
        kwargs.setdefault("maxinterval", LOG_INTERVAL_S)
        kwargs.setdefault("dynamic_ncols", False)
        kwargs.setdefault("ncols", 100)
    return tqdm(iterable, **kwargs)


@contextmanager
def quiet_dataset_writes():
    """Hide Hugging Face `datasets`' per-episode "Map" bars while we write episodes under our own bar (each
    `save_episode` draws two, which fill a log with two lines per episode)."""
    from datasets.utils import logging as ds_logging

    was_enabled = ds_logging.is_progress_bar_enabled()
    ds_logging.disable_progress_bar()
    try:
        yield
    finally:
        if was_enabled:
            ds_logging.enable_progress_bar()
