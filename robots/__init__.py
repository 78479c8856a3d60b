"""Robot descriptions and loaders (installed as ``robust_mpc.robots``)."""
