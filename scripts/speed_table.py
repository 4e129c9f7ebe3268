"""Print the README's speed table from a `dfswarm bench --json` result, or write it into the
README between its markers (--write).

    python scripts/speed_table.py [docs/bench.json] [--write README.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dfswarm.apps.bench_table import replace_in, speed_table

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("bench", nargs="?", default="docs/bench.json")
ap.add_argument("--write", metavar="README", help="replace the table in this file")
args = ap.parse_args()
table = speed_table(json.loads(Path(args.bench).read_text(encoding="utf-8")))
if args.write:
    p = Path(args.write)
    p.write_text(replace_in(p.read_text(encoding="utf-8"), table), encoding="utf-8")
else:
    print(table, end="")
