"""An exclusive lock between processes, for work done once (demos, the planner's overlay) that runs side by
side on one machine would otherwise race: the second would see the first's half-written files as an
interrupted run and remove or overwrite them."""

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

logger = logging.getLogger(__name__)


@contextmanager
def exclusive_lock(path: Path, what: str) -> Iterator[None]:
    """Hold an exclusive `flock` on `path` (created if missing) for the block.

    If another process holds it, log that this one waits for `what`, then wait. The kernel releases the lock
    when its holder exits, a crash included, so a stale lock file never blocks a later run. POSIX only, as
    ManiSkill is.
    """
    import fcntl  # not on Windows; imported here so the modules using the lock still import there

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            logger.warning("waiting for another process: %s (lock: %s)", what, path)
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
