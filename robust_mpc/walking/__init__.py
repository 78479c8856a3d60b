"""Walking: gait planning (footsteps, phases, ZMP reference, support polygons, swing feet), cart-table dynamics, preview control, step adaptation."""
