"""Parameter studies over whole closed-loop runs (sweeps in a process pool)."""
