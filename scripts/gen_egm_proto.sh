#!/usr/bin/env bash
# Regenerate adapters/egm/egm_pb2.py and egm_pb2.pyi from adapters/egm/egm.proto.
# Needs grpcio-tools and mypy-protobuf (dev extras). The generated files are committed so that
# a plain `pip install` works without protoc.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
[ -x "$PY" ] || PY=python3
BIN="$(dirname "$PY")"
cd "$ROOT"
# -I. with the path adapters/egm/egm.proto makes the generated module forceplan.adapters.egm.egm_pb2.
args=(-I. --python_out=.)
if [ -x "$BIN/protoc-gen-mypy" ]; then
    args+=(--plugin=protoc-gen-mypy="$BIN/protoc-gen-mypy" --mypy_out=.)
elif command -v protoc-gen-mypy >/dev/null 2>&1; then
    args+=(--mypy_out=.)
else
    args+=(--pyi_out=.)
fi
"$PY" -m grpc_tools.protoc "${args[@]}" forceplan/adapters/egm/egm.proto
# protoc stamps its own runtime version into the gencode and refuses older runtimes. The
# descriptor-builder API used here exists since protobuf 5.26 (our declared minimum), so lower
# the stamp to 5.26.0: the committed file then imports on any runtime >= 5.26.
"$PY" - <<'PYEOF'
import re
from pathlib import Path

p = Path("adapters/egm/egm_pb2.py")
s = p.read_text()
s, n = re.subn(
    r"(ValidateProtobufRuntimeVersion\(\s*_runtime_version\.Domain\.PUBLIC,)\s*\d+,\s*\d+,\s*\d+,",
    r"\1\n    5,\n    26,\n    0,",
    s,
)
if n != 1:
    raise SystemExit("could not patch the runtime version check in egm_pb2.py")
p.write_text(s)
PYEOF
"$PY" -c "from forceplan.adapters.egm import egm_pb2; print('ok', egm_pb2.DESCRIPTOR.package)"
