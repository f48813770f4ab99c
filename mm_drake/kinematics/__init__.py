"""Pure kinematics (no Drake systems): micro geometry, exact and approximate FK, IK, macro."""
