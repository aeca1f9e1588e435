"""The paper's wheel-soil model (Eqs. 1-6), each equation once, as compiled scalar kernels.

Every caller uses these: the validated public API (:class:`~qprover.terramechanics.ContactModel`,
:class:`~qprover.terramechanics.ContactPatch`, :func:`~qprover.terramechanics.slip_ratio`),
the plant's wheel law (``planar_sim.wheel_kernel``), the controller's kernels
(:mod:`qprover.control.kernels`), the slip-loop linearisation and the studies. numba
compiles a call from one jitted function to another as a direct call that LLVM inlines,
so the compiled callers pay nothing for the indirection; a call from plain Python pays
one dispatch.

The kernels take and return plain floats and do not validate (the public API does).
The conventions (signs, the slip formula, the odd extension of Eq. 5, the sign of
Eq. 6) are stated in ``docs/theory.md``.
"""

from __future__ import annotations

import math

from ..compiled import jit

__all__ = [
    "ROLL_GROUND",
    "ROLL_MAX",
    "ROLL_RIM",
    "SERIES_X",
    "bekker_normal_force",
    "compaction_resistance",
    "contact_length",
    "invert_shear_fraction",
    "janosi_traction",
    "lateral_force",
    "max_shear_force",
    "relax_lateral",
    "rolling_speed",
    "shear_fraction",
    "slip",
    "slip_partials",
]

#: Below this value of ``x = |s| l / K`` the shear fraction uses its Taylor series.
SERIES_X = 1e-3


# ---------------------------------------------------------------------------------------
# Eq. 1 (corrected): slip rate
# ---------------------------------------------------------------------------------------


@jit
def slip_partials(v: float, R_omega: float, floor: float) -> tuple[float, float, float]:
    """Slip rate and its partial derivatives (Eq. 1 as corrected, ``docs/theory.md``).

    ``s = (R w - v) / max(|R w|, |v|, floor)``, clipped to [-1, 1].

    Parameters
    ----------
    v : float
        Forward speed of the wheel centre over the ground [m/s].
    R_omega : float
        Rim speed R * omega [m/s].
    floor : float
        Speed floor of the denominator [m/s], > 0.

    Returns
    -------
    (float, float, float)
        ``(s [-], ds/d(R w) [s/m], ds/dv [s/m])``; both partials are 0 where s is
        clipped. On a tie of the denominator's candidates the rim speed wins while
        it is above the floor.
    """
    arw = R_omega if R_omega >= 0.0 else -R_omega
    av = v if v >= 0.0 else -v
    if arw >= av and arw > floor:
        den = arw
        ds_drw = v / (R_omega * arw)  # s = 1 - v / (R w) for R w > 0
        ds_dv = -1.0 / arw
    elif av > floor:
        den = av
        ds_drw = 1.0 / av  # s = R w / |v| - sign(v)
        ds_dv = -R_omega / (v * av)
    else:
        den = floor
        ds_drw = 1.0 / floor
        ds_dv = -1.0 / floor
    s = (R_omega - v) / den
    if s > 1.0:
        return 1.0, 0.0, 0.0
    if s < -1.0:
        return -1.0, 0.0, 0.0
    return s, ds_drw, ds_dv


@jit
def slip(v: float, R_omega: float, floor: float) -> float:
    """Slip rate s [-] in [-1, 1] (Eq. 1 as corrected); see :func:`slip_partials`."""
    arw = R_omega if R_omega >= 0.0 else -R_omega
    av = v if v >= 0.0 else -v
    den = arw if arw > av else av
    if den < floor:
        den = floor
    s = (R_omega - v) / den
    return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)


# ---------------------------------------------------------------------------------------
# Eqs. 2-4: Bekker pressure-sinkage, contact length, compaction resistance
# ---------------------------------------------------------------------------------------


@jit
def contact_length(z: float, D: float) -> float:
    """Contact length l(z) = sqrt(D z - z^2) [m], the chord at sinkage z [m] (D = 2R [m])."""
    q = D * z - z * z
    return math.sqrt(q) if q > 0.0 else 0.0


@jit
def bekker_normal_force(z: float, D: float, width: float, n: float, k_c: float,
                        k_phi: float) -> float:
    """Normal force F_n [N] at sinkage z [m] (Eq. 2, with r = min(w_w, l(z))).

    ``F_n = w_w (k_c / r + k_phi) (3 - n) sqrt(D) z^((2n + 1)/2) / 3``; 0 for z <= 0.
    """
    if z <= 0.0:
        return 0.0
    l = math.sqrt(D * z - z * z)
    r = width if width < l else l
    return (width * (k_c / r + k_phi) * (3.0 - n) * math.sqrt(D)) * z ** (
        (2.0 * n + 1.0) / 2.0) / 3.0


@jit
def compaction_resistance(z: float, D: float, width: float, n: float, k_c: float,
                          k_phi: float) -> float:
    """Compaction rolling resistance R_r [N] at sinkage z [m] (Eq. 4); 0 for z <= 0.

    ``R_r = w_w z^(n+1) / (n + 1) (k_c / r + k_phi)``, r = min(w_w, l(z)).
    """
    if z <= 0.0:
        return 0.0
    l = math.sqrt(max(D * z - z * z, 0.0))
    r = width if width < l else l
    return width * z ** (n + 1.0) / (n + 1.0) * (k_c / r + k_phi)


@jit
def max_shear_force(l: float, width: float, c: float, phi: float, Fn: float) -> float:
    """Maximum shear force F_m = l w_w c + F_n tan(phi) [N] of the patch (Eq. 5)."""
    return l * width * c + Fn * math.tan(phi)


# ---------------------------------------------------------------------------------------
# Eq. 5: Janosi-Hanamoto traction, odd in s, with its series near s = 0
# ---------------------------------------------------------------------------------------


@jit
def shear_fraction(x: float) -> tuple[float, float]:
    """``(g(x), g'(x))`` of Eq. 5, ``g(x) = 1 - (1 - exp(-x)) / x`` for x >= 0.

    The Taylor series below :data:`SERIES_X` (g ~ x/2 - x^2/6 + ...), one ``expm1``
    above it. Traction is ``F_t = F_m g(|s| l / K)``.
    """
    if x < SERIES_X:
        return (x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0))),
                0.5 - x * (1.0 / 3.0 - x * (1.0 / 8.0 - x / 30.0)))
    em = math.expm1(-x)
    return 1.0 + em / x, (-em - x * (em + 1.0)) / (x * x)


@jit
def janosi_traction(s: float, F_m: float, l_over_K: float) -> tuple[float, float]:
    """Raw traction F_t(s) [N] and its slope dF_t/ds [N] (Eq. 5, odd extension).

    ``F_t = sign(s) F_m [1 - K/(|s| l) (1 - exp(-|s| l / K))]``, ``F_t(0) = 0``, for a
    slip s in [-1, 1], the patch's maximum shear force F_m [N] and l/K [-].
    """
    a = s if s >= 0.0 else -s
    g, gd = shear_fraction(a * l_over_K)
    ft = F_m * g
    return (ft if s >= 0.0 else -ft), F_m * l_over_K * gd


@jit
def invert_shear_fraction(f: float, x_max: float) -> float:
    """Solve ``g(x) = f`` for x in [0, x_max], given 0 <= f < g(x_max) (Eq. 5 inverted).

    g is increasing and concave with g(x) <= x/2, so ``x0 = 2 f`` is a lower bound of
    the root; Newton's method from it converges monotonically from the left (each
    tangent lies above g) and quadratically near the root. For f >= 0.3 the start is
    one fixed-point step of ``x = (1 - exp(-x)) / (1 - f)`` from ``1 / (1 - f)``,
    within a few per cent of the root, after which Newton is monotone as well.
    """
    if f <= 0.0:
        return 0.0
    if f < 0.3:
        x = 2.0 * f
    else:
        q = 1.0 - f
        x = -math.expm1(-1.0 / q) / q
    for _ in range(60):
        g, d = shear_fraction(x)
        step = (g - f) / d
        x -= step
        if x <= 0.0:
            x = 2.0 * f
        elif abs(step) <= 1e-12 * x:
            break  # quadratic convergence: the next step would be below rounding
    return min(max(x, 0.0), x_max)


# ---------------------------------------------------------------------------------------
# Eq. 6 (corrected): lateral force, and the relaxation of the lateral displacement
# ---------------------------------------------------------------------------------------


@jit
def lateral_force(d_l: float, mu_Fn: float, d_ls: float) -> float:
    """Lateral force F_l [N] opposing the patch's lateral displacement d_l [m] (Eq. 6).

    ``F_l = -sign(d_l) mu_ls F_n (1 - exp(-|d_l| / d_ls))``, with ``mu_Fn = mu_ls F_n``
    [N] the saturated lateral force and ``d_ls`` [m] the lateral shear modulus.
    """
    if d_l > 0.0:
        return mu_Fn * math.expm1(-d_l / d_ls)
    if d_l < 0.0:
        return -mu_Fn * math.expm1(d_l / d_ls)
    return 0.0


#: Codes of :func:`rolling_speed`'s relaxation laws.
ROLL_MAX = 0  # max(|R w|, |v_x|): the speed at which the patch meets fresh soil
ROLL_RIM = 1  # |R w| alone
ROLL_GROUND = 2  # max(|R w|, |v|) with v the wheel centre's ground speed


@jit
def rolling_speed(law: int, R_omega: float, vx: float, vy: float) -> float:
    """Speed [m/s] at which the patch meets fresh soil, by relaxation law ``law``.

    :data:`ROLL_MAX` (the default): ``max(|R w|, |v_x|)``; :data:`ROLL_RIM`: ``|R w|``;
    :data:`ROLL_GROUND`: ``max(|R w|, sqrt(v_x^2 + v_y^2))`` (``docs/theory.md``).
    """
    arw = R_omega if R_omega >= 0.0 else -R_omega
    if law == ROLL_RIM:
        return arw
    if law == ROLL_GROUND:
        vg = math.sqrt(vx * vx + vy * vy)
        return arw if arw > vg else vg
    avx = vx if vx >= 0.0 else -vx
    return arw if arw > avx else avx


@jit
def relax_lateral(d_l: float, h: float, v_lat: float, v_roll: float, L: float,
                  d_max: float) -> float:
    """One linearly implicit step of the lateral patch displacement d_l [m].

    ``d(d_l)/dt = v_lat - (v_roll / L) d_l``: it grows with the patch's lateral sliding
    speed v_lat [m/s] and relaxes over the relaxation length L [m] as the wheel meets
    fresh soil at v_roll [m/s]; clipped to +-d_max [m] (the plastic limit). Step h [s].
    """
    d = (d_l + h * v_lat) / (1.0 + h * v_roll / L)
    if d > d_max:
        return d_max
    if d < -d_max:
        return -d_max
    return d
