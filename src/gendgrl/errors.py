"""The error every start-up check raises: the bottom of the start-up steps, importing nothing of gendgrl.

Start-up is one pass (gendgrl.train.train): 1. values (gendgrl.config_schema's table, then
gendgrl.config_checks), 2. hardware (gendgrl.hardware), 3. the run folder (gendgrl.runs), 4. build. Each step
imports only the steps before it and this module (tests/test_startup_layers.py).
"""


class ConfigError(ValueError):
    """A bad configuration value; the message names it and says what to pass instead."""
