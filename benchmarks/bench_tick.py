"""Per-tick latency of the whole-body controller (see ``wbc/bench.py`` and README.md).

Usage::

    python benchmarks/bench_tick.py --json /tmp/before.json
    python benchmarks/bench_tick.py --case panda trifinger --ticks 5000
    python benchmarks/bench_tick.py --compare /tmp/before.json /tmp/after.json

The same as ``wbc bench``.
"""

from __future__ import annotations

from wbc.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
