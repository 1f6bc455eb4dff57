#!/usr/bin/env bash
# The CPU-protocol grid, one cell at a time, from a worktree pinned at a commit (so edits in the main
# checkout cannot change a running cell); after each cell its record is committed in the main checkout.
#   bash benchmarks/cpu_protocol.sh <commit> <work dir> "<task>:<method> ..." [more affordtraj-benchmark flags]
# e.g. bash benchmarks/cpu_protocol.sh HEAD /work/bench "PushCube-v1:dp3 PushCube-v1:full StackCube-v1:dp3"
# Resumable: finished cells are skipped (their records are in benchmarks/results/cpu_protocol.jsonl, or
# in benchmarks/results/$RESULTS_NAME.jsonl with RESULTS_NAME set: variants and validation runs).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
commit="$(git -C "$repo" rev-parse "$1")"; work="$2"; cells="$3"; shift 3
results="$repo/benchmarks/results/${RESULTS_NAME:-cpu_protocol}.jsonl"
tree="$work/tree-${commit:0:12}"
[ -d "$tree" ] || git -C "$repo" worktree add --detach "$tree" "$commit"
for cell in $cells; do
  task="${cell%%:*}"; method="${cell##*:}"
  PYTHONPATH="$tree/src" AFFORDTRAJ_FAST_DATASET=1 "$repo/.venv/bin/python" -m lerobot_affordtraj.cli.benchmark \
    --tasks="$task" --methods="$method" --results="$results" --output_dir="$work/out" "$@" 2>&1 \
    | grep --line-buffered -E "^\[|demos:|Error|error" || true
  for try in 1 2 3 4 5; do
    if git -C "$repo" diff --quiet -- "$results" && git -C "$repo" ls-files --error-unmatch "$results" >/dev/null 2>&1; then break; fi
    git -C "$repo" add -- "$results" && git -C "$repo" commit -q -m "benchmark record: $task $method $* (${RESULTS_NAME:-CPU protocol}, cells at ${commit:0:12})" -- "$results" && break
    sleep 5
  done
done
