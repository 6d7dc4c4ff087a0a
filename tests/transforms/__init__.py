"""Tests of pst.transforms."""
