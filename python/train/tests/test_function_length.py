"""No Python function longer than 60 lines in the training package and in bench/ (a function
that long does several jobs: split it)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
ROOTS = (REPO / "python" / "train" / "planedepth_train", REPO / "bench")
MAX_LINES = 60


def long_functions(root: Path, limit: int = MAX_LINES) -> list[str]:
    """`file:line name (N lines)` (file relative to `root`) of every function or method under `root` over `limit` lines
    (from its `def` line, decorators excluded, to its last line)."""
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > limit:
                    found.append(f"{path.relative_to(root)}:{node.lineno} {node.name} ({n} lines)")
    return found


def test_the_checker_sees_a_long_function(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    (tmp_path / "m.py").write_text(f"def short():\n    return 1\n\n\ndef long():\n{body}\n")
    assert [s.split()[1] for s in long_functions(tmp_path)] == ["long"]
    assert long_functions(tmp_path, limit=MAX_LINES + 1) == []


def test_no_function_over_60_lines() -> None:
    found = [f for root in ROOTS for f in long_functions(root)]
    assert not found, "functions over 60 lines:\n" + "\n".join(found)
