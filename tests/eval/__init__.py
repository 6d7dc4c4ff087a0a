"""Tests of pst.eval."""
