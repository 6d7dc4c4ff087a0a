"""Tests of pst.cli."""
