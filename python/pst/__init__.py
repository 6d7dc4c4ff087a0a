"""pst: problem space transformations for out-of-distribution generalisation in behavioural cloning."""

from pst._native import __version__

__all__ = ["__version__"]
