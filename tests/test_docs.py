"""The README and docs/: the two set-up commands are on the front page, every relative link resolves, and no
internal ticket number leaks into the repository's text."""

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _pages():
    return [
        REPO / "README.md",
        *sorted((REPO / "docs").rglob("*.md")),
        *sorted((REPO / "examples").rglob("*.md")),
    ]


def test_front_page_holds_the_two_commands_and_the_results_picture():
    head = "\n".join((REPO / "README.md").read_text().splitlines()[:60])
    assert "bash scripts/quickstart.sh" in head and "bash scripts/test.sh" in head
    assert "benchmarks/results/benchmark.png" in head


def test_relative_links_resolve():
    broken = []
    for page in _pages():
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if (
                not target.startswith(("http://", "https://", "mailto:"))
                and not (page.parent / target).exists()
            ):
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, broken


def test_no_internal_ticket_numbers():
    files = subprocess.run(
        ["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    hits = []
    for rel in files:
        path = REPO / rel
        if path.suffix not in {".py", ".md", ".toml", ".sh", ".yaml", ".cff", ""} or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(errors="ignore").splitlines(), 1):
            # "issue #12" of this project; upstream references name their project ("ManiSkill issues #1100").
            if re.search(r"\bissues? #\d+", line, re.IGNORECASE) and not re.search(
                r"(lerobot|maniskill|huggingface)\S*\s+issues?", line, re.IGNORECASE
            ):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, hits


def test_readme_layout_matches_the_source_tree():
    """The README's Layout section: one line a folder; every folder it names exists, and every subpackage of
    src/lerobot_affordtraj (and the task registry's folder) has its line."""
    text = (REPO / "README.md").read_text()
    block = text.split("## Layout", 1)[1].split("```")[1]
    named = {m.rstrip("/") for m in re.findall(r"^(src/\S+/)", block, re.MULTILINE)}
    assert all((REPO / path).is_dir() for path in named), sorted(p for p in named if not (REPO / p).is_dir())
    package = REPO / "src" / "lerobot_affordtraj"
    folders = {f"src/lerobot_affordtraj/{p.parent.name}" for p in package.glob("*/__init__.py")}
    folders |= {
        "src/lerobot_affordtraj",
        "src/lerobot_policy_affordtraj",
        "src/lerobot_affordtraj/sim/maniskill/tasks",
    }
    assert folders <= named, sorted(folders - named)
