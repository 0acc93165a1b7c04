"""service/ stays readable: no function over 60 lines, no class over 250, unless a `# long:`
comment right above it says why (issue 8)."""

from __future__ import annotations

import ast
from pathlib import Path

SERVICE = Path(__file__).resolve().parents[2] / "service"
LIMITS = {ast.ClassDef: 250, ast.FunctionDef: 60, ast.AsyncFunctionDef: 60}


def _too_long() -> list[str]:
    found = []
    for path in sorted(SERVICE.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines))):
            limit = LIMITS.get(type(node))
            if limit is None:
                continue
            assert isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
            reason = any(
                line.lstrip().startswith("# long:") for line in lines[max(0, first - 4) : first - 1]
            )
            if length > limit and not reason:
                found.append(f"{path.relative_to(SERVICE)}:{node.lineno} {node.name} {length}")
    return found


def test_no_long_function_or_class_without_a_reason() -> None:
    assert _too_long() == []
