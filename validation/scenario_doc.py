"""Write the scenario format's reference, ``validation/scenarios/README.md``, from the option declarations.

``python -m validation.scenario_doc [--check]``

The text is :func:`reference.scenario.format_reference`, generated from the
frozen dataclasses that parse each section of a scenario file (Section 4's
values as their defaults), so the documentation cannot drift from the code.
Without ``--check`` the file is (re)written; with ``--check`` nothing is
written and the exit status is 1 when the file differs from the generated
text (0 when it is current).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reference.scenario import format_reference

README = Path(__file__).resolve().parent / "scenarios" / "README.md"


def is_current(path=README):
    """Whether ``path`` holds exactly the generated reference (Section 4's scenario format).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    bool
    """
    p = Path(path)
    return p.is_file() and p.read_text() == format_reference()


def write(path=README):
    """Write the generated reference of the scenario format (Section 4) to ``path``.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    pathlib.Path
    """
    p = Path(path)
    p.write_text(format_reference())
    return p


def main(argv=None):
    """The command line; returns the exit status (``--check``: 1 when the file is not current)."""
    p = argparse.ArgumentParser(prog="python -m validation.scenario_doc", description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="exit 1 if the file differs from the generated text")
    p.add_argument("--path", default=str(README), help=f"the file (default {README.relative_to(README.parents[2])})")
    a = p.parse_args(argv)
    if a.check:
        if is_current(a.path):
            return 0
        print(f"{a.path} is not current: run python -m validation.scenario_doc", file=sys.stderr)
        return 1
    print(f"wrote {write(a.path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
