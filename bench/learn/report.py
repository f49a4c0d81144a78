"""Tables of bench/learn: the console table and the markdown of docs/results.md."""

from __future__ import annotations

from .variants import TABLES, VARIANTS

DEPTH = [
    ("abs_rel", "Abs Rel", "{:.3f}"),
    ("sq_rel", "Sq Rel", "{:.3f}"),
    ("rmse", "RMSE", "{:.3f}"),
    ("rmse_log", "RMSE log", "{:.3f}"),
    ("a1", "A1", "{:.3f}"),
    ("a2", "A2", "{:.3f}"),
    ("a3", "A3", "{:.3f}"),
]
GROUND = [
    ("ground_iou", "ground IoU", "{:.3f}"),
    ("ground_precision", "precision", "{:.3f}"),
    ("ground_recall", "recall", "{:.3f}"),
    ("ground_roughness", "roughness", "{:.4f}"),
]


def metric(res: dict, kind: str, key: str) -> float | None:
    """A metric of one eval JSON (top level or under "metrics"), None when absent."""
    ev = res.get(kind) or {}
    for d in (ev, ev.get("metrics") or {}, ev.get("ground") or {}):
        if isinstance(d, dict) and key in d and isinstance(d[key], (int, float)):
            return float(d[key])
    return None


def fmt(v: float | None, f: str) -> str:
    return "–" if v is None else f.format(v)


def rows(results: dict, names: list[str], kind: str, ground: bool) -> list[list[str]]:
    out = []
    for n in names:
        if n not in results:
            continue
        r = results[n]
        cells = [n, VARIANTS[n][1]] + [fmt(metric(r, kind, k), f) for k, _, f in DEPTH]
        cells.append(fmt(r.get("mmp"), "{:.3f}"))
        if ground:
            cells += [fmt(metric(r, kind, k), f) for k, _, f in GROUND]
        out.append(cells)
    return out


def header(ground: bool) -> list[str]:
    h = ["variant", "what"] + [t for _, t, _ in DEPTH] + ["MMP"]
    return h + [t for _, t, _ in GROUND] if ground else h


def table(results: dict) -> str:
    """Plain console table, both GT kinds."""
    lines = []
    for kind in ("velodyne", "dense"):
        h = header(True)
        body = rows(results, list(results), kind, True)
        widths = [max(len(x) for x in col) for col in zip(h, *body)]
        lines.append(f"[{kind} GT]")
        for r in [h, *body]:
            lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    return "\n".join(lines)


def md_table(h: list[str], body: list[list[str]]) -> str:
    return "\n".join(["| " + " | ".join(h) + " |", "|" + "---|" * len(h)] + ["| " + " | ".join(r) + " |" for r in body])


def markdown(results: dict, tables: list[str]) -> str:
    """One markdown table per ablation table (or "main") and GT kind."""
    parts = []
    for t in tables:
        names = TABLES.get(t, list(results))
        for kind in ("velodyne", "dense"):
            parts.append(f"### {t}: {kind} GT\n\n" + md_table(header(True), rows(results, names, kind, True)))
    return "\n\n".join(parts) + "\n"
