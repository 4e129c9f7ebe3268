"""Write the generated reference pages: docs/reference/mission.md, sweep.md and cli.md.

    python scripts/make_reference.py            # write them
    python scripts/make_reference.py --check    # exit 1 if a committed page is out of date

Run it after adding or changing a key in src/dfswarm/mission/spec.py (or the sweep file's
src/dfswarm/apps/sweep_schema.py), a bundled scenario, or a command's options.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from dfswarm.apps.reference import reference_pages

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    check = "--check" in sys.argv[1:]
    os.chdir(ROOT)  # the sweep examples are named relative to the repository
    stale = []
    for rel, text in reference_pages(ROOT).items():
        path = ROOT / rel
        if path.exists() and path.read_text(encoding="utf-8") == text:
            continue
        stale.append(rel)
        if not check:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
    for rel in stale:
        print(f"{'out of date' if check else 'wrote'}: {rel}")
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
