"""Run the graspopt benchmark: ``python benchmarks/run.py [--quick] [--out DIR] [--seed N] [--json]``.

The same as ``graspopt bench`` (see :func:`graspopt.bench.run_benchmark`): writes
bench.json, bench.md, speed.png and quality.png into the output folder.
"""

from __future__ import annotations

import sys

from graspopt.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
