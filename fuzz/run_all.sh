#!/usr/bin/env bash
# The long fuzz runs of docs/reliability.md, niced (the machine is shared). About 10 min of CPU.
# Usage: fuzz/run_all.sh [LOG_DIR]   (from the repository root, after scripts/setup)
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
. scripts/env.sh
logs="${1:-$(mktemp -d)}"
mkdir -p "$logs"
run() {
  local name="$1"
  shift
  echo "[fuzz] $name: $*"
  { /usr/bin/time -f "[fuzz] $name: %e s wall, %U s user" nice -n 10 python -W ignore "$@"; } \
    >"$logs/$name.log" 2>&1 || { tail -20 "$logs/$name.log"; exit 1; }
  grep -E '^(fuzz_|Done|\[fuzz\])' "$logs/$name.log" | tail -3
}
run str fuzz/fuzz_str.py --runs 1000000 --seed 1 --hypothesis 200
run plant fuzz/fuzz_plant.py --runs 300000 --seed 1
run cdr fuzz/fuzz_cdr.py --runs 200000 "-artifact_prefix=$logs/"
run scenario fuzz/fuzz_scenario.py --runs 5000 "-artifact_prefix=$logs/"
run bagtools fuzz/fuzz_bagtools.py --runs 600 "-artifact_prefix=$logs/"
run nodes_str fuzz/fuzz_nodes.py --node str --runs 1000000 --run-scale 10 --batch 20 --seed 2
for node in plant supervisor; do
  run "nodes_$node" fuzz/fuzz_nodes.py --node "$node" --runs 100000 --seed 1
  run "nodes_${node}_secured" fuzz/fuzz_nodes.py --node "$node" --runs 100000 --seed 1 --secured
done
echo "[fuzz] logs in $logs"
