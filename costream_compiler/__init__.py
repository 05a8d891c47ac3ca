"""CoStream compiler: task specs -> frozen control plans."""

__version__ = "0.1.0"
