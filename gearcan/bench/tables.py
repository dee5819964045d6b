"""Tables of `gearcan bench`: the JSON document rendered as aligned text (terminal) or Markdown.

One row per (group, method); columns are the metrics of ``gearcan.bench.metrics`` with delays in ms.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

COLUMNS = (
    ("engagements", "eng"),
    ("within_250ms", "within 250 ms"),
    ("delay_ms.p50", "d p50"),
    ("delay_ms.p90", "d p90"),
    ("delay_ms.p99", "d p99"),
    ("delay_ms.max", "d max"),
    ("missed", "missed"),
    ("stalled", "stalled"),
    ("wrong_gear_fraction", "wrong gear"),
    ("n_delay_ms.p50", "N p50"),
    ("n_delay_ms.p90", "N p90"),
    ("n_delay_ms.max", "N max"),
    ("n_missed", "N missed"),
    ("spurious_switches_per_h", "spurious/h"),
)


def _get(row: Mapping[str, Any], key: str) -> Any:
    value: Any = row
    for part in key.split("."):
        if not isinstance(value, Mapping):
            return None
        value = value.get(part)
    return value


def _fmt(key: str, value: Any) -> str:
    if value is None:
        return "-"
    if key == "within_250ms":
        return f"{100 * value:.1f} %"
    if key == "wrong_gear_fraction":
        return f"{100 * value:.3f} %"
    if key.startswith(("delay_ms", "n_delay_ms")):
        return f"{value:.0f}"
    if key == "spurious_switches_per_h":
        return f"{value:.1f}"
    return str(value)


def rows(doc: Mapping[str, Any], section: str = "methods") -> list[tuple[str, str, Mapping[str, Any]]]:
    """(group, method, metrics) rows of one section: ``methods`` (group 'all'), ``per_maneuver``, ``robustness``."""
    if section == "methods":
        return [("all", m, v) for m, v in doc["methods"].items()]
    out = []
    for group, entry in doc.get(section, {}).items():
        for m, v in entry["methods"].items():
            out.append((group, m, v))
    return out


def _cells(table_rows: Sequence[tuple[str, str, Mapping[str, Any]]], group_title: str) -> list[list[str]]:
    head = [group_title, "method"] + [title for _, title in COLUMNS]
    body = [[g, m] + [_fmt(k, _get(v, k)) for k, _ in COLUMNS] for g, m, v in table_rows]
    return [head] + body


def text_table(table_rows: Sequence[tuple[str, str, Mapping[str, Any]]], group_title: str = "suite") -> str:
    """Aligned plain-text table (numbers right-aligned)."""
    cells = _cells(table_rows, group_title)
    widths = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    lines = []
    for j, r in enumerate(cells):
        parts = [c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))]
        lines.append("  ".join(parts).rstrip())
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(table_rows: Sequence[tuple[str, str, Mapping[str, Any]]], group_title: str = "suite") -> str:
    """GitHub Markdown table."""
    cells = _cells(table_rows, group_title)
    lines = ["| " + " | ".join(cells[0]) + " |", "|" + "|".join(["---", "---"] + ["---:"] * len(COLUMNS)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in cells[1:]]
    return "\n".join(lines)


def calibration_table(doc: Mapping[str, Any], markdown: bool = False) -> str:
    """Reliability curve per method: confidence bin, samples, mean confidence, accuracy."""
    lines = []
    for m, v in doc["methods"].items():
        cal = v.get("calibration")
        if not cal:
            continue
        head = f"{m}: ECE {cal['ece']}, Brier {cal['brier']}, {cal['samples']} valid ticks"
        lines.append(f"**{head}**" if markdown else head)
        if markdown:
            lines += ["", "| confidence bin | ticks | mean confidence | accuracy |", "|---|---:|---:|---:|"]
        for b in cal["bins"]:
            if not b["n"]:
                continue
            c, a = f"{b['confidence']:.3f}", f"{b['accuracy']:.3f}"
            if markdown:
                lines.append(f"| {b['lo']:.1f}-{b['hi']:.1f} | {b['n']} | {c} | {a} |")
            else:
                lines.append(f"  {b['lo']:.1f}-{b['hi']:.1f}  n={b['n']:>7}  confidence={c}  accuracy={a}")
        lines.append("")
    return "\n".join(lines)


def markdown_report(doc: Mapping[str, Any], command: str) -> str:
    """The whole Markdown document: command, overall table, per maneuver, robustness, calibration, paper-launch."""
    out = [
        f"### gearcan bench: suite `{doc['suite']}`, seed {doc['seed']}",
        "",
        f"Reproduce with `{command}`. {doc['engagements']} engagements in {doc['runs']} runs "
        f"({doc['duration_s']:.0f} s simulated); `stalled`: engagements with the engine stopped, not scored "
        "(docs/bench.md).",
        "",
        markdown_table(rows(doc, "methods")),
        "",
    ]
    if doc.get("paper_launch"):
        pl = doc["paper_launch"]
        out += [
            f"paper-launch, paper method: worst delay {_fmt('delay_ms', pl['worst_delay_ms'])} ms "
            f"(the paper: 70 ms), {pl['missed']} of {pl['engagements']} engagements missed.",
            "",
        ]
    if doc.get("per_maneuver"):
        out += ["#### Per maneuver", "", markdown_table(rows(doc, "per_maneuver"), "maneuver"), ""]
    if doc.get("robustness"):
        out += ["#### Robustness", "", markdown_table(rows(doc, "robustness"), "variant"), ""]
    cal = calibration_table(doc, markdown=True)
    if cal.strip():
        out += ["#### Calibration of the confidence", "", cal]
    return "\n".join(out).rstrip() + "\n"
