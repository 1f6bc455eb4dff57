"""The README and docs/: the two set-up commands are on the front page, every relative link resolves, and no
internal ticket number leaks into the repository's text."""

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _pages():
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "examples").rglob("*.md"))]


def test_front_page_holds_the_two_commands_and_the_results_picture():
    head = "\n".join((REPO / "README.md").read_text().splitlines()[:60])
    assert "bash scripts/quickstart.sh" in head and "bash scripts/test.sh" in head
    assert "benchmarks/results/benchmark.png" in head


def test_relative_links_resolve():
    broken = []
    for page in _pages():
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not target.startswith(("http://", "https://", "mailto:")) and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, broken


def test_no_internal_ticket_numbers():
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    hits = []
    for rel in files:
        path = REPO / rel
        if path.suffix not in {".py", ".md", ".toml", ".sh", ".yaml", ".cff", ""} or not path.is_file():
            continue
        for n, line in enumerate(path.read_text(errors="ignore").splitlines(), 1):
            # "issue #12" of this project; upstream references name their project ("ManiSkill issues #1100").
            if re.search(r"\bissues? #\d+", line, re.IGNORECASE) and not re.search(
                    r"(lerobot|maniskill|huggingface)\S*\s+issues?", line, re.IGNORECASE):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, hits
