"""Structural and control physics: shear building, control laws, closed-loop simulator,
ground motions."""
