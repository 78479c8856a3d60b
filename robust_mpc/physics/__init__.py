"""Physics simulation with MuJoCo: load a description, joint servos, contacts, pushes,
measurements.

:mod:`.model` compiles a URDF into a :class:`~.model.PhysicsModel`, :mod:`.sim` steps it
(:class:`~.sim.Simulator`), and :mod:`.interface` states what a walking controller may use
of a simulator (:class:`~.interface.WalkingSimulator`): nothing outside this package touches
MuJoCo objects.
"""
