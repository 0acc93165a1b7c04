#!/usr/bin/env bash
# `pip install .` into a fresh venv in a temporary folder, then `forceplan demo exp1 --fast`
# there: the installed package, with its configs as package data, runs without the checkout.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PYTHON="${PYTHON:-python3.11}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
"$PYTHON" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install --quiet "$ROOT"
cd "$WORK"
"$WORK/venv/bin/forceplan" demo exp1 --fast --out "$WORK/run" > "$WORK/demo.txt"
grep -q "e_fz" "$WORK/demo.txt" || { cat "$WORK/demo.txt"; exit 1; }
test -s "$WORK/run/metrics.json"
echo "wheel check: installed forceplan ran the exp1 demo outside the checkout"
