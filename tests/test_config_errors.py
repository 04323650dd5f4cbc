"""The corpus of bad task-stack files in tests/bad_configs/: each one exits with code 2 and
a one-paragraph message naming the file, the line where it can, the key and the fix.

Each file states what the message must contain in its ``# expect:`` lines.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from wbik.cli import main

CORPUS = sorted((Path(__file__).parent / "bad_configs").glob("*.yaml"))


def test_the_corpus_is_large_enough():
    assert len(CORPUS) >= 20


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_bad_config_exits_2_and_names_the_key(path):
    expected = [line.split("# expect:", 1)[1].strip() for line in path.read_text().splitlines()
                if line.startswith("# expect:")]
    assert expected, f"{path.name} states no expectation"
    res = CliRunner().invoke(main, ["check", str(path)])  # in-process: no start-up cost
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.exception is None or \
        isinstance(res.exception, SystemExit)
    assert str(path) in res.stderr
    for text in expected:
        if text.startswith(":"):  # a line number: file:LINE:
            text = f"{path}{text}"
        assert text in res.stderr, (text, res.stderr)
