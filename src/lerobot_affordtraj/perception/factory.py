"""Build perception backends by type name or configuration: `make_segmenter`, `make_tracker`.

The backend modules are imported here only when a backend is built (importing the package stays light).
"""

import dataclasses

from .configs import PoseTrackerConfig, SegmenterConfig


def _config(base: type, kind: str, name_or_config, overrides: dict):
    if isinstance(name_or_config, base):
        if overrides:
            return dataclasses.replace(name_or_config, **overrides)
        return name_or_config
    known = sorted(base.get_known_choices())
    if not isinstance(name_or_config, str) or name_or_config not in known:
        raise ValueError(f"Unknown {kind} {name_or_config!r}: known {kind}s are {known}.")
    cls = base.get_choice_class(name_or_config)
    fields = sorted(f.name for f in dataclasses.fields(cls))
    unknown = sorted(set(overrides) - set(fields))
    if unknown:
        raise ValueError(f"{kind} {name_or_config!r} has no option(s) {unknown}; its options are {fields}.")
    return cls(**overrides)


def make_segmenter(name_or_config: "str | SegmenterConfig", camera=None, **options):
    """A `Segmenter` from a type name ("tabletop", "grounding_dino_sam") and config options, or from a
    `SegmenterConfig` (options then override its fields). `camera` (a `PinholeCamera`) goes to
    backends that use geometry (tabletop)."""
    from .segmentation import SEGMENTERS

    config = _config(SegmenterConfig, "segmenter", name_or_config, options)
    if config.type not in SEGMENTERS:
        raise ValueError(f"segmenter type {config.type!r} has a config but no implementation in SEGMENTERS.")
    cls = SEGMENTERS[config.type]
    if config.type == "tabletop":
        return cls(config, camera=camera)
    return cls(config)


def make_tracker(name_or_config: "str | PoseTrackerConfig", **options):
    """A `PoseTracker` from a type name ("icp", "foundationpose") and config options, or from a
    `PoseTrackerConfig` (options then override its fields)."""
    from .tracking import TRACKERS

    config = _config(PoseTrackerConfig, "tracker", name_or_config, options)
    if config.type not in TRACKERS:
        raise ValueError(f"tracker type {config.type!r} has a config but no implementation in TRACKERS.")
    return TRACKERS[config.type](config)
