"""Rewrite the generated tables of docs/faults.md from flexlink.runtime.fault_matrix.

Usage: python docs/gen_faults.py   (about 10 s: it runs the fault matrix)
The text between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` is replaced;
everything else in the file is kept.
"""

from __future__ import annotations

import re
from pathlib import Path

from flexlink.runtime import fault_matrix as fm

DOC = Path(__file__).with_name("faults.md")


def replace_block(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
    if not pattern.search(text):
        raise SystemExit(f"{DOC}: markers for {name!r} not found")
    return pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)


def main() -> None:
    text = DOC.read_text()
    text = replace_block(text, "policy", fm.policy_table())
    text = replace_block(text, "matrix", fm.matrix_table(fm.run_matrix()))
    DOC.write_text(text)
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
