"""Table 1 of the paper as a validated, frozen parameter set, and every derived quantity.

All values are SI. Nothing here knows of FMI or of solvers: this is the single place a
default value, a unit or an allowed range of a gear-pair parameter is declared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

#: How the constant term of the fault-pulse Fourier series is taken (docs/model.md §2):
#: "exact" is the pulse's true mean k_3/z_p; "paper" is the printed 2 k_3/z_p.
PULSE_MEANS = ("exact", "paper")

#: Highest Fourier order of the stiffness series; the C model's coefficient arrays have this
#: size (emitted into its generated header).
N_MAX_LIMIT = 200

#: Worst dips of the truncated stiffness series below 1, per unit k_1 and k_3: the square
#: wave and the fault pulse overshoot by Gibbs' ~9 % of their jumps (0.5 k_1 + 0.09 k_1;
#: k_3 + 0.18 k_3). The mesh stiffness stays positive while
#: 1 - DIP_PER_K1 k_1 - DIP_PER_K3 k_3 (- the paper's extra pulse mean) > 0.
DIP_PER_K1 = 0.59
DIP_PER_K3 = 1.18

#: Smallest accepted length, inertia and stiffness. The model divides by these (pressure
#: angle, equivalent masses, mesh frequency), so 0 is refused; the bounds are far below any
#: real gear (1 µm, 1e-12 kg m², 1 N/m) and are inclusive, as FMI's min attribute is.
MIN_LENGTH = 1e-6
MIN_INERTIA = 1e-12
MIN_STIFFNESS = 1.0


@dataclass(frozen=True)
class ParameterInfo:
    """Unit, allowed range and meaning of one parameter (used for docs, errors, FMU tables)."""

    unit: str
    minimum: float | None
    maximum: float | None
    description: str


def _p(default, unit, minimum, maximum, description):
    info = ParameterInfo(unit, minimum, maximum, description)
    return field(default=default, metadata={"info": info})


@dataclass(frozen=True)
class GearParameters:
    """Gear-pair data (the paper's Table 1, docs/model.md §1), validated on construction."""

    z_p: int = _p(6, "1", 1, None, "number of teeth of the pinion (driving gear)")
    z_g: int = _p(6, "1", 1, None, "number of teeth of the gear (driven); r_p/r_g = z_p/z_g")
    a: float = _p(0.120, "m", MIN_LENGTH, None, "centre distance")
    b: float = _p(1.0e-4, "m", 0.0, None, "half backlash (0: no dead zone)")
    r_p: float = _p(0.056382, "m", MIN_LENGTH, None, "base radius of the pinion")
    r_g: float = _p(0.056382, "m", MIN_LENGTH, None, "base radius of the gear")
    r_ag: float = _p(0.063, "m", MIN_LENGTH, None, "tip (addendum) radius of the gear")
    I_p: float = _p(1.0, "kg.m2", MIN_INERTIA, None, "moment of inertia of the pinion")
    I_g: float = _p(1.0, "kg.m2", MIN_INERTIA, None, "moment of inertia of the gear")
    k_av: float = _p(2.164e9, "N/m", MIN_STIFFNESS, None, "mean mesh stiffness")
    k_1: float = _p(0.2, "1", 0.0, 1.0, "relative peak-to-peak mesh stiffness variation k_a/k_av")
    k_3: float = _p(0.1, "1", 0.0, 1.0, "relative stiffness loss of the broken-tooth mesh k_b/k_av")
    zeta_1: float = _p(0.02, "1", 0.0, None, "mesh damping ratio")
    F_av: float = _p(0.2, "1", 0.0, None, "nondimensional mean load T_p/(r_p k_av b)")
    F_e: float = _p(0.5, "1", 0.0, None, "nondimensional static error amplitude e_a/b")
    n_max: int = _p(10, "1", 1, N_MAX_LIMIT, "highest Fourier order kept in the stiffness series")
    pulse_mean: str = field(default="exact", metadata={"info": ParameterInfo(
        "", None, None, "constant term of the fault pulse: 'exact' k_3/z_p or 'paper' 2k_3/z_p")})

    def __post_init__(self) -> None:
        validate(self)

    # ---- derived quantities (docs/model.md §1: computed, never typed in) -------------------------
    @property
    def pressure_angle(self) -> float:
        """Operating pressure angle β [rad], from cos β = (r_p + r_g)/a."""
        return math.acos((self.r_p + self.r_g) / self.a)

    @property
    def line_of_action(self) -> float:
        """Length L between the tangent points of the line of action [m]."""
        return math.sqrt(self.a**2 - (self.r_p + self.r_g) ** 2)

    @property
    def m_p(self) -> float:
        """Equivalent mass of the pinion on the line of action I_p/r_p² [kg]."""
        return self.I_p / self.r_p**2

    @property
    def m_g(self) -> float:
        """Equivalent mass of the gear on the line of action I_g/r_g² [kg]."""
        return self.I_g / self.r_g**2

    @property
    def m_e(self) -> float:
        """Equivalent mass of the pair m_p m_g/(m_p + m_g) [kg]."""
        return self.m_p * self.m_g / (self.m_p + self.m_g)

    @property
    def omega_e(self) -> float:
        """Mesh natural frequency sqrt(k_av/m_e) [rad/s]."""
        return math.sqrt(self.k_av / self.m_e)

    @property
    def c_m(self) -> float:
        """Mesh damping coefficient 2 ζ_1 m_e ω_e [N.s/m]."""
        return 2.0 * self.zeta_1 * self.m_e * self.omega_e

    @property
    def zeta_2(self) -> float:
        """Pinion damping ratio c_m/(2 m_p ω_e) [1]."""
        return self.c_m / (2.0 * self.m_p * self.omega_e)

    @property
    def kappa(self) -> float:
        """Mass ratio m_e/m_p = (ω_1p/ω_e)² of the nondimensional ȳ equation [1]."""
        return self.m_e / self.m_p

    @property
    def e_a(self) -> float:
        """Static transmission error amplitude F_e b [m]."""
        return self.F_e * self.b

    @property
    def T_p_nominal(self) -> float:
        """Nominal pinion torque F_av k_av b r_p [N.m]."""
        return self.F_av * self.k_av * self.b * self.r_p

    @property
    def T_g_nominal(self) -> float:
        """Load torque balancing the nominal pinion torque, T_p r_g/r_p [N.m]."""
        return self.T_p_nominal * self.r_g / self.r_p

    @property
    def s_max(self) -> float:
        """Half length of the active contact path, sqrt(r_ag² − r_g²) − r_g tan β [m]."""
        return math.sqrt(self.r_ag**2 - self.r_g**2) - self.r_g * math.tan(self.pressure_angle)

    @property
    def pitch_arm_p(self) -> float:
        """Friction arm of the pinion at the pitch point, r_p tan β [m]."""
        return self.r_p * math.tan(self.pressure_angle)

    @property
    def pulse_constant(self) -> float:
        """Constant term of the fault-pulse series (relative to k_av) [1]."""
        mean = self.k_3 / self.z_p
        return 2.0 * mean if self.pulse_mean == "paper" else mean

    # ---- nondimensional form ------------------------------------------------------------
    def omega_bar(self, omega_p: float) -> float:
        """Nondimensional mesh frequency ω̄ = z_p ω_p/ω_e for a pinion speed ω_p [rad/s]."""
        return self.z_p * omega_p / self.omega_e

    def omega_p_for(self, omega_bar: float) -> float:
        """Pinion speed [rad/s] at which the mesh frequency is ω̄ ω_e."""
        return omega_bar * self.omega_e / self.z_p

    def with_changes(self, **changes) -> GearParameters:
        """A validated copy with some fields changed."""
        return replace(self, **changes)


def parameter_info(name: str) -> ParameterInfo:
    """Unit, range and meaning of a field of GearParameters."""
    for f in fields(GearParameters):
        if f.name == name:
            return f.metadata["info"]
    raise KeyError(name)


def _range_text(info: ParameterInfo) -> str:
    lo = "" if info.minimum is None else f"{info.minimum:g} ≤ "
    hi = "" if info.maximum is None else f" ≤ {info.maximum:g}"
    return f"{lo}value{hi}"


def check_range(name: str, value) -> None:
    """Raise ValueError unless value lies in the declared (inclusive) range of parameter name."""
    info = parameter_info(name)
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    if ok and info.minimum is not None:
        ok = value >= info.minimum
    if ok and info.maximum is not None:
        ok = value <= info.maximum
    if not ok:
        raise ValueError(f"{name} = {value!r} is out of range: allowed {_range_text(info)}"
                         f" [{info.unit}] ({info.description})")


def validate(p: GearParameters) -> None:
    """Raise ValueError naming the offending parameter and its allowed range."""
    for f in fields(p):
        value = getattr(p, f.name)
        if f.name == "pulse_mean":
            if value not in PULSE_MEANS:
                raise ValueError(f"pulse_mean = {value!r}: allowed one of {PULSE_MEANS}")
            continue
        if f.type in ("int", int) and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ValueError(f"{f.name} = {value!r} must be an integer")
        check_range(f.name, value)
    if not p.a > p.r_p + p.r_g:
        raise ValueError(f"a = {p.a!r} m must exceed r_p + r_g = {p.r_p + p.r_g!r} m "
                         "(the line of action needs cos β = (r_p + r_g)/a < 1)")
    if abs(p.r_p * p.z_g - p.r_g * p.z_p) > 1e-9 * p.r_p * p.z_g:
        raise ValueError(f"r_p/r_g = {p.r_p / p.r_g:.6g} must equal z_p/z_g = {p.z_p / p.z_g:.6g}"
                         " (base radii of meshing gears are proportional to their teeth)")
    if not p.r_ag > p.r_g:
        raise ValueError(f"r_ag = {p.r_ag!r} m must exceed r_g = {p.r_g!r} m (tip radius)")
    s_max = p.s_max
    if not 0.0 < s_max <= p.pitch_arm_p:
        raise ValueError(f"r_ag = {p.r_ag!r} m gives a half contact path s_max = {s_max:.4g} m; "
                         f"allowed 0 < s_max ≤ r_p tan β = {p.pitch_arm_p:.4g} m")
    # The stiffness must stay positive (DIP_PER_K1, DIP_PER_K3: Gibbs' overshoot).
    extra_mean = p.pulse_constant - p.k_3 / p.z_p  # non-zero only for the paper's constant
    worst = 1.0 - DIP_PER_K1 * p.k_1 - DIP_PER_K3 * p.k_3 - extra_mean
    if worst <= 0.0:
        raise ValueError(f"k_1 = {p.k_1!r}, k_3 = {p.k_3!r}: the mesh stiffness could become "
                         "negative; allowed 0.59 k_1 + 1.18 k_3 (+ the paper's extra pulse "
                         "mean) < 1")


def validate_operating_point(alpha: float, mu: float) -> None:
    """Fault factor α ∈ [0, 1] and friction coefficient μ ≥ 0, finite."""
    if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and 0.0 <= alpha <= 1.0):
        raise ValueError(f"alpha = {alpha!r} is out of range: allowed 0 ≤ alpha ≤ 1 "
                         "(fault factor: 0 healthy, 1 broken tooth)")
    if not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu = {mu!r} is out of range: allowed 0 ≤ mu (sliding friction)")
