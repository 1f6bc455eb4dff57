"""Output that stays readable in log files.

Progress bars: the usual tqdm bar on a terminal; off a terminal (a log, CI, a background run) one line at
most every 30 s instead of one per update. Log level: LeRobot's CLIs print INFO and up; per-episode detail
of this package (each anchor, each reused cloud) is DEBUG, shown with `AFFORDTRAJ_LOG_LEVEL=DEBUG`, except
the events an evaluation summary counts (`*_EVENT`): one line each, which the benchmark and the quickstart
count in lerobot-eval's log.
"""

import logging
import os
import sys
from contextlib import contextmanager

from tqdm import tqdm

#: Seconds between progress lines when stderr is not a terminal.
LOG_INTERVAL_S = 30.0
#: Environment variable: a logging level name (DEBUG, INFO, ...) for this package's loggers.
LOG_LEVEL_ENV_VAR = "AFFORDTRAJ_LOG_LEVEL"
#: Starts the line an episode with empty-cloud frames logs when it ends (WARNING: it is also seen from a
#: vector env's worker process), followed by "<n> frame(s)".
EMPTY_CLOUD_EVENT = "affordtraj event: empty-cloud frames in the episode:"
#: Starts the line each episode start whose anchor fell back logs (WARNING at the 1st, 10th, 100th ...,
#: INFO otherwise), followed by the method used ("memory_contact" or "medoid").
ANCHOR_FALLBACK_EVENT = "affordtraj event: anchor fallback to"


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


def sparse_warning_level(n: int) -> int:
    """WARNING for the 1st, 10th, 100th, ... occurrence of a repeated warning, DEBUG for the others (a long
    evaluation then logs a handful of lines, each with its running count)."""
    return logging.WARNING if n >= 1 and str(n).rstrip("0") == "1" else logging.DEBUG


def configure_log_level_from_env() -> None:
    """Honour `AFFORDTRAJ_LOG_LEVEL`: this package's records at that level and up go to stderr through a
    handler of their own (LeRobot's console handler drops DEBUG), in LeRobot's format."""
    name = os.environ.get(LOG_LEVEL_ENV_VAR, "").strip().upper()
    if not name:
        return
    level = logging.getLevelNamesMapping().get(name)
    if level is None:
        raise ValueError(
            f"{LOG_LEVEL_ENV_VAR}={name!r} is no logging level: use DEBUG, INFO, WARNING or ERROR."
        )
    package = logging.getLogger("lerobot_affordtraj")
    if not any(getattr(h, "_affordtraj", False) for h in package.handlers):
        handler = logging.StreamHandler()
        handler.setFormatter(
            logging.Formatter("%(levelname)s %(asctime)s %(name)s %(message)s", "%Y-%m-%d %H:%M:%S")
        )
        handler._affordtraj = True
        package.addHandler(handler)
    package.setLevel(level)
    package.propagate = False  # else INFO and up would print twice (here and through LeRobot's handler)
