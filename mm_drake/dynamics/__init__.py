"""Pure dynamics (no Drake systems): the micro's closed-form equations of motion (paper §1.2)."""
