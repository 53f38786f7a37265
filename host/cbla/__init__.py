"""Host side of the CBLA sculpture: bus protocol, logging, configuration, trees, plots."""

__version__ = "0.1.0"
