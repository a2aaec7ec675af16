"""Suite-wide test hygiene."""

import logging

import pytest


@pytest.fixture(autouse=True)
def _restore_logger_levels():
    """Commands under test may quieten library loggers for their own run; put every level back afterwards so
    a later test's ``caplog`` still sees INFO records."""
    manager = logging.Logger.manager
    before = {name: lg.level for name, lg in manager.loggerDict.items() if isinstance(lg, logging.Logger)}
    root_level = logging.getLogger().level
    yield
    for name, lg in list(manager.loggerDict.items()):
        if isinstance(lg, logging.Logger):
            lg.setLevel(before.get(name, logging.NOTSET))
    logging.getLogger().setLevel(root_level)
