"""Reproduction of the paper's results: the stiffness curves of figures 5–7, the steady-state
responses of figures 8–12 (in the paper's nondimensional units and in physical units), and
every check of docs/paper.md on them.

`reproduce(out_dir)` writes the figures (PNG), the analysed records (records.npz) and
report.json, and returns a `PaperReport`. The records come from an engine (gearfmu.paper.
engines): the native GearPair.fmu by default, or scipy's DOP853 on Eq. 16 (`engine="scipy"`),
the independent reference. The modules: settings (choices and thresholds), engines (records),
analyse (one record → RunAnalysis), checks (RunAnalysis → Check), figures, report.
"""

from .analyse import RunAnalysis
from .checks import Check
from .engines import ENGINES
from .report import PaperReport, reproduce

__all__ = ["ENGINES", "Check", "PaperReport", "RunAnalysis", "reproduce"]
