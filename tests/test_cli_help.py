"""Every flag of our CLIs has a description and its default in `--help`, taken from the `Args:` docstrings."""

import dataclasses
import importlib
import subprocess
import sys

import pytest

from lerobot_affordtraj.cli.help_text import documented, parse_args_section

from .helpers import PROBE_TIMEOUT_S

CLIS = {
    "affordtraj-benchmark": ("benchmark", "BenchmarkConfig"),
    "affordtraj-build-memory": ("build_memory", "BuildMemoryConfig"),
    "affordtraj-enrich": ("enrich", "EnrichConfig"),
    "affordtraj-eval-pose": ("eval_pose", "EvalPoseConfig"),
    "affordtraj-maniskill-demos": ("maniskill_demos", "DemosConfig"),
    "affordtraj-quickstart": ("quickstart", "QuickstartConfig"),
    "affordtraj-show": ("show", "ShowConfig"),
}


def test_parse_args_section_joins_continuations_and_stops_at_the_section_end():
    doc = """Summary line.

    Args:
        alpha: First line
            continued here.
        beta (int): Second.

    Returns: nothing to see.
    """
    assert parse_args_section(doc) == {"alpha": "First line continued here.", "beta": "Second."}
    assert parse_args_section("no section") == {}


def _fields(cls, prefix=""):
    """(dotted name, field) of every leaf field, nested config dataclasses expanded."""
    import typing

    from lerobot_affordtraj.cli.help_text import _dataclass_types

    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        subs = _dataclass_types(hints.get(f.name, f.type))
        if subs:
            for sub in subs:
                yield from _fields(sub, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f


@pytest.mark.parametrize("script", sorted(CLIS))
def test_every_field_has_help_text(script):
    module, name = CLIS[script]
    cls = getattr(importlib.import_module(f"lerobot_affordtraj.cli.{module}"), name)
    missing = [dotted for dotted, f in _fields(cls) if not f.metadata.get("custom_args", {}).get("help")]
    assert not missing, f"{script}: fields without an `Args:` entry: {missing}"


def test_help_output_shows_description_and_default():
    out = subprocess.run(
        [sys.executable, "-m", "lerobot_affordtraj.cli.quickstart", "--help"],
        capture_output=True,
        text=True,
        timeout=PROBE_TIMEOUT_S,
        check=False,
    ).stdout
    flat = " ".join(out.split())
    assert "--steps int Training steps. (default: 2400)" in flat
    assert "--eval_seed int First evaluation seed" in flat


def test_documented_keeps_explicit_help_and_reaches_nested_configs():
    @dataclasses.dataclass
    class Inner:
        """Args:
        x: The x.
        """

        x: int = 1

    @dataclasses.dataclass
    class Outer:
        """Args:
        inner: Nested.
        y: Documented.
        """

        inner: Inner | None = None
        y: int = dataclasses.field(default=2, metadata={"custom_args": {"help": "explicit"}})

    documented(Outer)
    assert dataclasses.fields(Inner)[0].metadata["custom_args"]["help"] == "The x."
    assert dataclasses.fields(Outer)[1].metadata["custom_args"]["help"] == "explicit"
