"""Physics simulation with MuJoCo: load a description, joint servos, contacts, pushes, measurements."""
