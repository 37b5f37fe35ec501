"""The ``towcable`` command line, the top of the house: it may import ``towcable_env``, ``baselines`` and ``agents``."""
