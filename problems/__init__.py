"""Problem definitions shipped with robust-mpc (installed as ``robust_mpc.problems``)."""
