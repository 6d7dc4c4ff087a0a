"""Tests of pst.run."""
