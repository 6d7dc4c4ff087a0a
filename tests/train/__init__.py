"""Tests of pst.train."""
