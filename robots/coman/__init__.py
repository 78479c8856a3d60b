"""Our own COMAN description: parameter table and URDF builder."""
