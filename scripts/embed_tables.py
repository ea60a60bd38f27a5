"""Copy the benchmark tables of benchmarks/results/ into the README between their markers.

    python scripts/embed_tables.py
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MARKERS = {"reproduce-table": "reproduce_paper.md", "accuracy-table": "accuracy_cost.md"}


def table_of(md: str) -> str:
    """The markdown table and the lines after it (everything from the first '|' line)."""
    lines = md.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    return "\n".join(lines[start:]).strip()


def main() -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    for marker, name in MARKERS.items():
        body = table_of((ROOT / "benchmarks" / "results" / name).read_text())
        block = f"<!-- {marker} -->\n{body}\n<!-- /{marker} -->"
        pattern = re.compile(rf"<!-- {marker} -->(?:.*?<!-- /{marker} -->)?", re.S)
        text, n = pattern.subn(lambda _: block, text, count=1)
        if n != 1:
            raise SystemExit(f"marker <!-- {marker} --> not found in README.md")
    readme.write_text(text)


if __name__ == "__main__":
    main()
