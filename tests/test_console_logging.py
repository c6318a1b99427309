"""The CLI's log configuration: $GPRTWIN_LOG picks the level; a bad value falls back with a warning."""

import logging

import pytest

from scenarios.console_logging import LOG_LEVEL_ENV, configure_logging


@pytest.fixture(autouse=True)
def _restore_root_level():
    root = logging.getLogger()
    level = root.level
    yield
    root.setLevel(level)


def test_level_from_environment(monkeypatch):
    monkeypatch.setenv(LOG_LEVEL_ENV, "debug")
    assert configure_logging() == logging.DEBUG and logging.getLogger().level == logging.DEBUG
    monkeypatch.delenv(LOG_LEVEL_ENV)
    assert configure_logging() == logging.WARNING


def test_bad_level_warns_and_uses_the_default(monkeypatch, capsys):
    monkeypatch.setenv(LOG_LEVEL_ENV, "loud")
    assert configure_logging("INFO") == logging.INFO
    assert "is not a logging level" in capsys.readouterr().err
