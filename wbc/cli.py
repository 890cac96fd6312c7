"""The ``wbc`` command: benchmarks, demos and the model list.

.. code-block:: text

    wbc bench [--case NAME ...] [--ticks N] [--quick] [--json FILE] [--compare A B]
    wbc demo {trifinger,insertion} [ARGS ...]
    wbc models
    wbc --version

Demos are the scripts in ``examples/`` of a source checkout (they are not installed): the
command loads ``examples/<file>.py`` next to the package and calls its ``main(argv)`` with the
remaining arguments.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import wbc

from . import bench
from .errors import WbcError

__all__ = ["DEMOS", "main", "build_parser", "demo_path"]

#: demo name -> example script (``examples/<file>.py`` in a source checkout)
DEMOS: dict[str, str] = {
    "trifinger": "trifinger_cube",
    "insertion": "panda_insertion",
}


def demo_path(name: str) -> Path:
    """Where the example script of demo ``name`` is expected (it may not exist)."""
    if name not in DEMOS:
        raise WbcError(f"unknown demo {name!r}; valid demos: {list(DEMOS)}")
    return Path(wbc.__file__).resolve().parents[1] / "examples" / f"{DEMOS[name]}.py"


def _load_demo(name: str) -> ModuleType:
    path = demo_path(name)
    if not path.is_file():
        raise WbcError(
            f"demo {name!r} needs the example script {str(path)!r}, which is missing: demos "
            "run from a source checkout of wbc (git clone, then pip install -e .)"
        )
    spec = importlib.util.spec_from_file_location(f"wbc_demo_{DEMOS[name]}", path)
    if spec is None or spec.loader is None:
        raise WbcError(f"cannot load the example script {str(path)!r}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not callable(getattr(module, "main", None)):
        raise WbcError(f"example script {str(path)!r} has no main(argv) function")
    return module


def _cmd_bench(args: argparse.Namespace) -> int:
    return bench.run_from_args(args)


def _cmd_demo(args: argparse.Namespace) -> int:
    module = _load_demo(args.name)
    code = module.main(list(args.args))
    return int(code or 0)


def _cmd_models(args: argparse.Namespace) -> int:
    from wbc.models import MODEL_NAMES

    for name in MODEL_NAMES:
        print(name)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``wbc`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog="wbc",
        description="Optimization-based whole-body control: benchmarks, demos, models.",
    )
    parser.add_argument("--version", action="version", version=f"wbc {wbc.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p_bench = sub.add_parser(
        "bench",
        help="per-tick latency of the controller",
        description="Per-tick latency of the whole-body controller in closed-loop cases "
        "(median, p95, p99 and a per-phase breakdown, in µs).",
    )
    bench.add_arguments(p_bench)
    p_bench.set_defaults(func=_cmd_bench)

    p_demo = sub.add_parser(
        "demo",
        help="run an example scenario (needs a source checkout)",
        description="Run examples/<script>.py of a source checkout: "
        + ", ".join(f"{n} = examples/{f}.py" for n, f in DEMOS.items())
        + ". Arguments after the name go to the demo (try: wbc demo NAME --help).",
    )
    p_demo.add_argument("name", choices=list(DEMOS), help="the demo")
    p_demo.add_argument("args", nargs=argparse.REMAINDER, help="arguments for the demo")
    p_demo.set_defaults(func=_cmd_demo)

    p_models = sub.add_parser(
        "models",
        help="list the model names",
        description="List the names accepted by wbc.models.load(name).",
    )
    p_models.set_defaults(func=_cmd_models)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``wbc`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except WbcError as exc:
        print(f"wbc {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
