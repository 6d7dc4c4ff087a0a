"""Frame changes and problem spaces (P, T1, T2)."""
