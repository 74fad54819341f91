"""Drivetrain of components around the gear pair (docs/drivetrain.md): the component
equations (components), the monolithic reference (reference) and the static equilibrium
(equilibrium)."""
