"""Drivetrain of components around the gear pair (docs/drivetrain.md): the component
equations (components), the monolithic reference (reference) and the static equilibrium
(equilibrium); SSP systems (ssp), the co-simulation master (master) and the
`gearfmu system` runner (runner), docs/cosimulation.md."""
