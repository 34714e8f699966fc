"""The index of ``paper_notes.md`` names code and tests that exist (every equation, lemma and theorem).

Section 2 of the notes is a table: one row per equation (or tight group), lemma, theorem and remark of the
paper, with the functions that implement it (``module.function`` inside ``reference``) and the tests that check
it (``tests/test_x.py::test_name``).  This test resolves every name and fails on one that is missing, and fails
when an equation of the paper has no row.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTES = ROOT / "paper_notes.md"
N_EQUATIONS = 29  # the paper's numbered equations (1)-(29); the appendix's (A.x) are listed where used
CLAIMS = ("Lemma 1", "Theorem 1", "Remark 1", "Remark 2", "Remark 3")

CODE = re.compile(r"`([a-z_]+(?:\.[A-Za-z_][A-Za-z0-9_]*)+)`")
TEST = re.compile(r"`(tests/test_[a-z0-9_]+\.py)::([A-Za-z0-9_]+)`")


def index_rows(text=None):
    """``(label, code cell, test cell)`` of every row of the index table (section 2 of the notes)."""
    text = NOTES.read_text() if text is None else text
    start = text.index("<!-- section: index -->")
    end = text.index("\n## ", start)
    rows = []
    for line in text[start:end].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and not set(cells[0]) <= set("-: ") and cells[1:] != ["code", "test"]:
            rows.append(tuple(cells))
    return rows


def _resolve(dotted):
    """The object ``reference.<dotted>`` (or ``validation.<...>`` as written), or ``None``."""
    parts = dotted.split(".")
    root = [] if parts[0] == "validation" else ["reference"]
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(root + parts[:k]))
        except ModuleNotFoundError:
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr, None)
            if obj is None:
                return None
        return obj
    return None


def _test_names(path):
    tree = ast.parse((ROOT / path).read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}


def _equations_covered(rows):
    covered = set()
    for label, _, _ in rows:
        for a, b in re.findall(r"\((\d+)\)(?:\s*-\s*\((\d+)\))?", label):
            lo, hi = int(a), int(b or a)
            covered.update(range(lo, hi + 1))
    return covered


def test_index_has_a_row_for_every_equation_lemma_and_theorem():
    rows = index_rows()
    missing = sorted(set(range(1, N_EQUATIONS + 1)) - _equations_covered(rows))
    assert missing == [], f"equations without a row in the index: {missing}"
    labels = " ".join(r[0] for r in rows)
    assert [c for c in CLAIMS if c not in labels] == []


def test_every_row_names_a_function_and_a_test():
    for label, code, tests in index_rows():
        assert CODE.findall(code), f"{label}: expected `module.function` in the code column, got {code!r}"
        assert TEST.findall(tests), f"{label}: expected `tests/test_x.py::test_name` in the test column, got {tests!r}"


@pytest.mark.parametrize("label, code, tests", index_rows(), ids=[r[0][:30] for r in index_rows()])
def test_every_name_in_the_index_resolves(label, code, tests):
    for dotted in CODE.findall(code):
        assert _resolve(dotted) is not None, f"{label}: `{dotted}` is not an object of reference/"
    for path, name in TEST.findall(tests):
        assert (ROOT / path).is_file(), f"{label}: {path} does not exist"
        assert name in _test_names(path), f"{label}: {path}::{name} does not exist"


def test_the_checker_fails_on_a_missing_name():
    """The resolution above can fail: a planted wrong name is not found."""
    assert _resolve("control_law.central_input") is not None
    assert _resolve("control_law.no_such_function") is None
    fake = "<!-- section: index -->\n| (1) x | `kinematics.unicycle_rates` | `tests/test_kinematics.py::nope` |\n\n## next"
    (_, _, tests), = index_rows(fake)
    assert "nope" not in _test_names(TEST.findall(tests)[0][0])
