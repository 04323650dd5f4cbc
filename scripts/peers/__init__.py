"""The peers' sides of the benchmarks (Pink in this venv, PlaCo in its own), and the options
the benchmark scripts share to find PlaCo's interpreter."""

from __future__ import annotations

from pathlib import Path

DEFAULT_PLACO_PYTHON = Path(__file__).resolve().parents[3] / "placo-venv" / "bin" / "python"


def add_placo_options(parser) -> None:
    parser.add_argument("--no-placo", action="store_true")
    parser.add_argument("--placo-python", default=str(DEFAULT_PLACO_PYTHON),
                        help="PlaCo's interpreter (its venv pins pin 3.8; see BENCHMARKS.md)")


def placo_python(args) -> str | None:
    """The interpreter to run PlaCo's side with, or None (said why) to skip it."""
    if args.no_placo:
        return None
    if not Path(args.placo_python).exists():
        print(f"PlaCo skipped: no interpreter at {args.placo_python}")
        return None
    return args.placo_python
