"""Suite-wide test hygiene."""

import logging

import pytest


def _levels() -> dict[str, int]:
    return {name: lg.level for name, lg in logging.Logger.manager.loggerDict.items() if isinstance(lg, logging.Logger)}


@pytest.fixture(scope="session")
def _baseline_logger_levels():
    return _levels(), logging.getLogger().level


@pytest.fixture(autouse=True)
def _restore_logger_levels(_baseline_logger_levels):
    """Commands under test (also in module-scoped fixtures) may quieten library loggers for their own run; put
    every level back to the session's baseline after each test so a later test's ``caplog`` sees INFO records."""
    yield
    before, root_level = _baseline_logger_levels
    for name, lg in list(logging.Logger.manager.loggerDict.items()):
        if isinstance(lg, logging.Logger):
            lg.setLevel(before.get(name, logging.NOTSET))
    logging.getLogger().setLevel(root_level)
