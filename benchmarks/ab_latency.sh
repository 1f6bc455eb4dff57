#!/usr/bin/env bash
# Per-chunk policy latency and anchor-step latency of two commits, interleaved in one run (A B A B ...), so
# machine load falls on both alike. Prints the relevant lines of bench_policy.py / bench_affordance.py per round.
#   bash benchmarks/ab_latency.sh <commit A> <commit B> [rounds=3]
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"; rounds="${3:-3}"
declare -A tree
for c in "$1" "$2"; do
  sha="$(git -C "$repo" rev-parse --short=12 "$c")"; t="${TMPDIR:-/tmp}/ab-$sha"
  [ -d "$t" ] || git -C "$repo" worktree add -q --detach "$t" "$sha"
  tree[$c]="$t"
done
for r in $(seq "$rounds"); do
  for c in "$1" "$2"; do
    echo "== round $r, $c ($(git -C "${tree[$c]}" rev-parse --short=12 HEAD))"
    PYTHONPATH="${tree[$c]}/src:$repo/benchmarks" "$repo/.venv/bin/python" "$repo/benchmarks/bench_policy.py" \
      --repeats 7 --skip-paper-timing 2>/dev/null | grep -E "^(affordtraj|diffusion) *:"
    PYTHONPATH="${tree[$c]}/src:$repo/benchmarks" "$repo/.venv/bin/python" "$repo/benchmarks/bench_affordance.py" \
      --repeats 10 2>/dev/null | grep -E "^(episode start|later frames)"
  done
done
