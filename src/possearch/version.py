"""The version of possearch: the one place it is written (a leaf module).

``pyproject.toml`` reads it (``[tool.setuptools.dynamic]``); ``possearch --version``, the
flight plans' ``creator``, the summaries and the experiment database take it from here, and
the tests check that the installed metadata and the CHANGELOG's newest section agree.
"""

__version__ = "0.4.0"
