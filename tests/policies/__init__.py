"""Tests of pst.policies."""
