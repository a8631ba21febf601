"""The Optuna RDB storage of a study (SQLite by default, any SQLAlchemy URL for many workers), and
database URLs with their credentials masked for every message and log line."""

from __future__ import annotations

import re
import time
import urllib.parse
import warnings
from pathlib import Path
from typing import Any

import optuna

from .defaults import DEFAULT_STORAGE, HEARTBEAT_S

MASK = "***"
#: Query parameters of a database URL that hold a secret (libpq's and SQLAlchemy's names).
_SECRET_QUERY = re.compile(r"([?&](?:password|passwd|pwd|sslpassword)=)[^&#]*", re.IGNORECASE)


def url_secrets(url: str) -> list[str]:
    """The secrets written in ``url``: its password (as written and decoded) and secret query values."""
    found: list[str] = []
    _, sep, rest = url.partition("://")
    if sep and "@" in rest:
        cred = rest.rpartition("@")[0]
        if ":" in cred:
            found.append(cred.split(":", 1)[1])
    found += [m.group(0).split("=", 1)[1] for m in _SECRET_QUERY.finditer(url)]
    found += [urllib.parse.unquote(s) for s in found]
    return sorted({s for s in found if s}, key=len, reverse=True)  # longest first: no partial masking


def mask_url(url: str) -> str:
    """``url`` with its password and secret query values replaced by ``***``, whether or not
    SQLAlchemy can parse it (``postgresql://alice:***@host/db``).

    Not SQLAlchemy's ``URL.render_as_string(hide_password=True)``: the URLs whose errors we report
    are often the ones it cannot parse (a password with an unescaped ``@``, a broken host), and it
    leaves ``?password=`` in the query.
    """
    head, sep, rest = url.partition("://")
    if sep and "@" in rest:
        cred, _, host = rest.rpartition("@")  # the last @: a password may hold an unescaped one
        if ":" in cred:
            url = f"{head}://{cred.split(':', 1)[0]}:{MASK}@{host}"
    return _SECRET_QUERY.sub(lambda m: m.group(1) + MASK, url)


def mask_secrets(text: str, url: str) -> str:
    """``text`` (an error message, a log line) with every secret of ``url`` replaced by ``***``."""
    for secret in url_secrets(url):
        text = text.replace(secret, MASK)
    return text


def open_storage(url: str | None = None, heartbeat: int = HEARTBEAT_S) -> optuna.storages.RDBStorage:
    """An RDB storage with heartbeats: a trial silent for ``2 * heartbeat`` s is failed and re-queued.

    A URL that cannot be opened (bad syntax, missing driver, unreachable server) is a one-line
    ``ValueError`` that shows the URL with its credentials masked.
    """
    given = url = url or DEFAULT_STORAGE
    if url.startswith(("postgresql://", "postgres://")):  # the driver we install: psycopg 3
        url = "postgresql+psycopg://" + url.split("://", 1)[1]
    if heartbeat < 1:
        raise ValueError(f"--heartbeat must be a positive number of seconds, got {heartbeat}")
    engine: dict[str, Any] = {}
    if url.startswith("sqlite:///"):
        db = url[len("sqlite:///"):]
        if db and db != ":memory:":
            Path(db).parent.mkdir(parents=True, exist_ok=True)
        engine = {"connect_args": {"timeout": 60}}  # workers wait for each other's writes
    for attempt in range(3):  # workers starting together may race to create the tables
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            try:
                return optuna.storages.RDBStorage(
                    url, engine_kwargs=engine, heartbeat_interval=int(heartbeat),
                    heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3))
            except Exception as exc:  # SQLAlchemy's errors: bad URL, missing driver, server down
                error = exc
                if isinstance(exc, ImportError) or "Could not parse" in str(exc):
                    break
                time.sleep(0.5 + attempt)
    message = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    raise ValueError(f"cannot open storage {mask_url(given)!r}: {mask_secrets(message, given)}") from None


def fail_stale(study: optuna.Study) -> None:
    """Mark the trials of workers that stopped beating as FAIL (and re-queue them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
