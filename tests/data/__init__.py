"""Tests of pst.data."""
