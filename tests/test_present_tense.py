"""The package's comments and docstrings, and those of the research scripts (``analysis/``), say what the
code is now, not how it came to be.

History (issue numbers, sessions, what changed when) lives in CHANGELOG.md; a reference to it in the
code goes stale the day the code changes again.
"""

import re
from pathlib import Path

import geomagnav

HISTORY = re.compile(r"\b[Ii]ssue \d+|\b[Ss]ession \d+|SPEC section|SPEC §")


def test_no_history_in_the_package() -> None:
    package = Path(geomagnav.__file__).parent
    analysis = Path(__file__).resolve().parents[1] / "analysis"
    offenders = [f"{path.relative_to(root.parent)}:{n}: {line.strip()}"
                 for root in (package, analysis)
                 for path in sorted(root.rglob("*.py"))
                 for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
                 if HISTORY.search(line)]
    assert not offenders, "history in the code (it belongs in CHANGELOG.md):\n" + "\n".join(offenders)


def test_the_pattern() -> None:
    assert HISTORY.search("see issue 17")
    assert HISTORY.search("as in session 11")
    assert not HISTORY.search("an issue with the fit")
