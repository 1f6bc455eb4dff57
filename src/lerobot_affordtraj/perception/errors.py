"""Errors of the perception backends: the target object could not be found or followed.

Both are `RuntimeError`s a caller can catch to re-detect (segment again, `reset()` + `init()` the tracker)
or to stop an episode safely; their messages name the backend, the prompt or frame, what was measured and
what to try.
"""


class ObjectLostError(RuntimeError):
    """The target object was not found: no detection, an empty mask, or a mask below the minimum size.

    Attributes:
        backend: Name of the segmenter / tracker type that failed (e.g. "tabletop", "icp").
        prompt: The text prompt that selected the object (segmenters), or None.
    """

    def __init__(self, message: str, *, backend: str, prompt: str | None = None):
        super().__init__(message)
        self.backend = backend
        self.prompt = prompt


class TrackingLostError(ObjectLostError):
    """The pose tracker could not register a frame (too few points, or fitness below the threshold).

    The tracker keeps its last good state, so a later `track()` with a better cloud may continue, and
    `reset()` + `init()` re-starts from a fresh detection.

    Attributes:
        frame: Index of the failed frame (0 = the `init` frame, 1 = the first `track` call, ...).
        fitness: Fraction of the frame's (downsampled) points with a model point within the
            correspondence distance, or None when registration was not attempted.
        inlier_rmse: RMS distance (m) of those correspondences, or None.
        num_points: Number of points the frame's cloud had.
    """

    def __init__(
        self,
        message: str,
        *,
        backend: str,
        frame: int,
        num_points: int,
        fitness: float | None = None,
        inlier_rmse: float | None = None,
    ):
        super().__init__(message, backend=backend)
        self.frame = frame
        self.num_points = num_points
        self.fitness = fitness
        self.inlier_rmse = inlier_rmse
