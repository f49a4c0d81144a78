"""The measured tables of docs/*.md, regenerated from their raw numbers in bench/out/doc_*.json.

    python3 bench/tables.py            # rewrite every table between its markers in docs/
    python3 bench/tables.py --check    # exit 1 and name each committed table that differs
    python3 bench/tables.py --show NAME

A table in a doc sits between ``<!-- table:NAME -->`` and ``<!-- /table:NAME -->``; NAME is a key of
``tables`` in one of the bench/out/doc_*.json files. Each table's JSON holds its rows (numbers as
measured), its columns (header, format), the machine (a key of bench/out/machines.json), when it
ran, under which conditions and the command that made it; the generated block starts with one
line naming them. Standard library only (no torch, no numpy): tests/test_doc_tables.py runs it.

To update a table after a new run: put the run's numbers into its JSON (a new row or new rows,
the old ones to CHANGELOG.md if they are superseded), then run this script.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "bench" / "out"
DOCS = REPO / "docs"
BLOCK = re.compile(r"(<!-- table:(?P<name>[a-z0-9_-]+) -->\n)(?P<body>.*?)(<!-- /table:(?P=name) -->)", re.S)


def load() -> tuple[dict, dict]:
    """(tables by name, machines by key) from bench/out."""
    machines = json.loads((OUT / "machines.json").read_text())["machines"]
    tables: dict[str, dict] = {}
    for path in sorted(OUT.glob("doc_*.json")):
        for name, table in json.loads(path.read_text())["tables"].items():
            if name in tables:
                raise SystemExit(f"table {name} is defined twice (second time in {path.name})")
            tables[name] = {**table, "_file": path.name}
    return tables, machines


def cell(value: object, col: dict, bold: bool, dash: str) -> str:
    if value is None:
        text = dash
    elif isinstance(value, str) or "fmt" not in col:
        text = str(value)
    else:
        text = format(value * col.get("scale", 1), col["fmt"]) + col.get("suffix", "")
    return f"**{text}**" if bold and value is not None else text


def caption(table: dict, machines: dict) -> str:
    """The line above the table: machine, time, conditions, command."""
    parts = []
    if "machine" in table:
        parts.append(f"Machine: {machines[table['machine']]['name']}")
    for key in ("when", "conditions"):
        if key in table:
            parts.append(table[key])
    line = "; ".join(parts)
    if "command" in table:
        cmds = table["command"] if isinstance(table["command"], list) else [table["command"]]
        line += (". " if line else "") + "Command: " + ", then ".join(f"`{c}`" for c in cmds)
    return line + "." if line else ""


def render(table: dict, machines: dict) -> str:
    cols, dash = table["columns"], table.get("dash", "–")
    lines = []
    head = caption(table, machines)
    if head:
        lines += [head, ""]
    lines.append("| " + " | ".join(c["header"] for c in cols) + " |")
    lines.append("|" + "|".join(c.get("align", "---") for c in cols) + "|")
    for row in table["rows"]:
        bold = set(row.get("_bold", ()))
        cells = (cell(row.get(c["key"]), c, c["key"] in bold, dash) for c in cols)
        lines.append("|" + "|".join(f" {text} " if text else " " for text in cells) + "|")
    return "\n".join(lines) + "\n"


def machines_table(machines: dict) -> dict:
    """The machines list of docs/benchmarks.md, itself a generated table."""
    rows = [{"key": k, "name": m["name"], "seen": m["seen"]} for k, m in machines.items()]
    return {
        "columns": [
            {"key": "key", "header": "key"},
            {"key": "name", "header": "machine"},
            {"key": "seen", "header": "runs on it"},
        ],
        "rows": rows,
    }


def regenerate(text: str, tables: dict, machines: dict, doc: str, problems: list[str], changed: list[str]) -> str:
    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name == "machines":
            body = render(machines_table(machines), machines)
        elif name not in tables:
            problems.append(f"{doc}: table {name} has no JSON in bench/out/doc_*.json")
            return m.group(0)
        else:
            body = render(tables[name], machines)
        if body != m.group("body"):
            changed.append(name)
            source = tables.get(name, {}).get("_file", "machines.json")
            problems.append(f"{doc}: table {name} differs from what bench/out/{source} generates")
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(sub, text)


def run(check: bool, docs: Path = DOCS) -> tuple[list[str], list[str]]:
    """(problems, names of the tables that differ); rewrites the docs unless check."""
    tables, machines = load()
    problems: list[str] = []
    changed: list[str] = []
    used: set[str] = set()
    for path in sorted(docs.glob("*.md")) + [REPO / "README.md"]:
        text = path.read_text()
        used |= {m.group("name") for m in BLOCK.finditer(text)}
        shown = path.relative_to(REPO).as_posix() if path.is_relative_to(REPO) else str(path)
        new = regenerate(text, tables, machines, shown, problems, changed)
        if not check and new != text:
            path.write_text(new)
    for name, table in tables.items():
        if docs != DOCS:
            continue
        if name not in used:
            problems.append(f"table {name} ({table['_file']}) is in no doc")
        elif table.get("doc") and f"<!-- table:{name} -->" not in (REPO / table["doc"]).read_text():
            problems.append(f"table {name} is not in {table['doc']}, where its JSON says it is")
    return problems, changed


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if a committed table differs")
    p.add_argument("--show", metavar="NAME", help="print one table as generated")
    p.add_argument("--docs", type=Path, default=DOCS, help="the folder of the docs (default: docs/)")
    a = p.parse_args()
    if a.show:
        tables, machines = load()
        print(render(tables[a.show], machines), end="")
        return
    problems, changed = run(a.check, a.docs.resolve())
    if not a.check:
        problems = [p for p in problems if "differs" not in p]
        print(f"rewrote {len(changed)} table(s): {', '.join(changed) or 'none'}")
    for line in problems:
        print(line, file=sys.stderr)
    if problems:
        sys.exit(1)


if __name__ == "__main__":
    main()
