"""The FMU host layer: the one place where gearfmu opens, instantiates and talks to FMUs
(docs/architecture.md, "The host layer").

- :mod:`.interface`: `Interface`, what an FMU declares (read once), and the value checks;
- :mod:`.instance`: `Fmu` (opened and extracted once, cleaned up), `Instance` (one callback
  policy, values by name, states).
"""

from .instance import Fmu, FmuCallError, Instance, open_fmu
from .interface import Capabilities, Interface, InterfaceError, Variable, read_interface

__all__ = ["Capabilities", "Fmu", "FmuCallError", "Instance", "Interface", "InterfaceError",
           "Variable", "open_fmu", "read_interface"]
