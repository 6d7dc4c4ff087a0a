"""pst's tests: tests/<package>/test_<module>.py for the modules of python/pst/<package>/, tests/test_<module>.py for the top-level modules (docs/ARCHITECTURE.md)."""
