"""The study's storage (experiments.tune.storage): a database password never appears in a message."""

from __future__ import annotations

import pytest

from geomagnav.cli import main
from geomagnav.experiments.tune.storage import mask_secrets, mask_url

SECRET = "S3cretPW"


@pytest.mark.parametrize(("url", "masked"), [
    ("postgresql://alice:S3cretPW@127.0.0.1:1/db", "postgresql://alice:***@127.0.0.1:1/db"),
    ("postgresql://alice:S3c@retPW@db.example/x", "postgresql://alice:***@db.example/x"),  # unescaped @
    ("postgresql://alice@host/db?password=S3cretPW&sslmode=require", "postgresql://alice@host/db?password=***&sslmode=require"),
    ("sqlite:///results/tune/optuna.db", "sqlite:///results/tune/optuna.db"),
    ("postgresql://alice@host/db", "postgresql://alice@host/db"),
])
def test_mask_url_by_hand(url: str, masked: str) -> None:
    assert mask_url(url) == masked


def test_mask_secrets_hides_the_password_anywhere_in_a_message() -> None:
    url = "postgresql://alice:S3cret%40PW@host/db"  # the password S3cret@PW, URL-escaped
    assert mask_secrets("auth failed for S3cret@PW (url S3cret%40PW)", url) == "auth failed for *** (url ***)"


@pytest.mark.parametrize(("command", "url"), [
    ("tune", "postgresql://alice:S3cretPW@127.0.0.1:1/db"),  # no server there
    ("sweep", "postgresql://alice:S3cretPW@nohost.invalid/db"),  # a host that does not resolve
    ("tune", "mysql://alice:S3cretPW@127.0.0.1/db"),  # a driver that is not installed
    ("sweep", "postgresql://alice:S3cretPW@[::1/db"),  # a URL SQLAlchemy cannot parse
    ("tune", "mysql://alice@127.0.0.1/db?password=S3cretPW"),
])
def test_a_storage_that_cannot_open_is_one_line_without_the_password(command: str, url: str,
                                                                    capfd: pytest.CaptureFixture[str]) -> None:
    count = ["--trials", "1"] if command == "tune" else ["--seeds", "1"]
    assert main([command, "--algo", "ppo-lstm", *count, "--timesteps", "2048", "--storage", url]) == 2
    out, err = capfd.readouterr()
    assert SECRET not in out + err and err.count("\n") == 1 and "cannot open storage" in err, err
    assert "alice" in err and "***" in err
