"""The estimated contact (F_m, l/K, R_r at the static load) and the soil it stands for.

The controller uses the soil only through the contact at its load: F_m and l/K (the
traction curve, Eq. 5) and R_r (Eq. 4). Those three are what the estimator identifies
(``docs/estimation.md``, *Identifiability*). :func:`soil_from_contact` turns them back
into a full :class:`~qprover.terramechanics.Soil` that reproduces them exactly at the
static load, holding what the data cannot fix at the prior:

* the sinkage exponent ``n`` and the ratio ``k_c : k_phi``;
* the split of F_m between cohesion and friction (``c`` and ``tan(phi)`` scale together);
* ``mu_ls / tan(phi)`` and ``d_ls / K`` (the lateral law keeps the prior's relation).

The sinkage follows from R_r in closed form: dividing Eq. 4 by Eq. 2 at the same
sinkage, ``R_r / F_n = 3 sqrt(z / D) / ((n + 1)(3 - n))``, whatever k_c, k_phi and
r = min(w_w, l). Then one scale of (k_c, k_phi) makes Eq. 2 carry F_n at that z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ParameterError
from ..physics import (
    bekker_normal_force,
    compaction_resistance,
    contact_length,
    janosi_traction,
    max_shear_force,
)
from ..terramechanics import ContactModel, ContactPatch, Soil
from ..vehicle import VehicleParams

__all__ = ["Contact", "contact_of", "patch_from_contact", "rr_bounds", "soil_from_contact"]

#: Largest static sinkage of an estimated soil, as a fraction of the wheel radius.
Z_MAX_FRACTION = 0.9
#: Smallest static sinkage, as a fraction of the wheel radius.
Z_MIN_FRACTION = 1e-12


@dataclass(frozen=True)
class Contact:
    """The contact at the static load that the controller uses.

    Attributes
    ----------
    F_m : float
        Maximum shear force [N] (Eq. 5).
    l_over_K : float
        Contact length over shear modulus [-].
    R_r : float
        Compaction rolling resistance [N] (Eq. 4).
    """

    F_m: float
    l_over_K: float
    R_r: float

    @property
    def F_tmax(self) -> float:
        """F_t(1) [N]."""
        return float(janosi_traction(1.0, self.F_m, self.l_over_K)[0])

    def traction(self, s: float) -> float:
        """F_t(s) [N] (Eq. 5, odd extension)."""
        return float(janosi_traction(s, self.F_m, self.l_over_K)[0])


def contact_of(soil: Soil, vehicle: VehicleParams) -> Contact:
    """The contact (F_m, l/K, R_r) of ``soil`` at the vehicle's static load (Eq. 21)."""
    p = ContactModel(soil, vehicle.wheel).patch(vehicle.normal_load)
    return Contact(F_m=p.F_m, l_over_K=p.l_over_K, R_r=p.R_r)


def _rr_of_z(z: float, n: float, Fn: float, D: float) -> float:
    return Fn * 3.0 * math.sqrt(z / D) / ((n + 1.0) * (3.0 - n))


def rr_bounds(prior: Soil, vehicle: VehicleParams) -> tuple[float, float]:
    """Bounds [N] of an estimated R_r: the static sinkage within
    [:data:`Z_MIN_FRACTION`, :data:`Z_MAX_FRACTION`] of the radius (with the prior's n),
    so that an estimated soil always carries the wheel."""
    R = vehicle.radius
    D = 2.0 * R
    Fn = vehicle.normal_load
    return (_rr_of_z(Z_MIN_FRACTION * R, prior.n, Fn, D),
            _rr_of_z(Z_MAX_FRACTION * R, prior.n, Fn, D))


def _geometry(prior: Soil, vehicle: VehicleParams, R_r: float) -> tuple[float, float, float]:
    """(z [m], l [m], alpha [-]) for an R_r [N] with the prior's n and k_c : k_phi."""
    n = prior.n
    R = vehicle.radius
    D = 2.0 * R
    w = vehicle.width
    Fn = vehicle.normal_load
    z = D * (R_r * (n + 1.0) * (3.0 - n) / (3.0 * Fn)) ** 2
    z = min(max(z, Z_MIN_FRACTION * R), Z_MAX_FRACTION * R)
    alpha = Fn / bekker_normal_force(z, D, w, n, prior.k_c, prior.k_phi)
    return z, contact_length(z, D), alpha


def soil_from_contact(prior: Soil, vehicle: VehicleParams, contact: Contact) -> Soil:
    """The soil that has ``contact`` at the static load, the rest held at ``prior``.

    Parameters
    ----------
    prior : Soil
        The prior: gives n, k_c : k_phi, c : tan(phi), mu_ls / tan(phi), d_ls / K.
    vehicle : VehicleParams
        The rover (wheel geometry, Eq. 21 load).
    contact : Contact
        F_m [N], l/K [-] and R_r [N] (R_r is clipped to :func:`rr_bounds`).

    Returns
    -------
    Soil
        A valid soil (every field within the ranges of :class:`Soil`).

    Raises
    ------
    ParameterError
        When F_m or l/K is not a positive finite number.
    """
    F_m, lam = float(contact.F_m), float(contact.l_over_K)
    if not (math.isfinite(F_m) and F_m > 0.0 and math.isfinite(lam) and lam > 0.0):
        raise ParameterError(f"contact = {contact!r}: expected F_m > 0 and l_over_K > 0")
    lo, hi = rr_bounds(prior, vehicle)
    R_r = min(max(float(contact.R_r), lo), hi) if math.isfinite(contact.R_r) else prior_rr(
        prior, vehicle)
    _z, l, alpha = _geometry(prior, vehicle, R_r)
    Fn = vehicle.normal_load
    beta = F_m / max_shear_force(l, vehicle.width, prior.c, prior.phi, Fn)
    phi = math.atan(beta * math.tan(prior.phi))
    K = l / lam
    # Soil.override keeps mu_ls / tan(phi) and d_ls / K of the prior.
    return prior.override(k_c=alpha * prior.k_c, k_phi=alpha * prior.k_phi, c=beta * prior.c,
                          phi=phi, K=K)


def prior_rr(prior: Soil, vehicle: VehicleParams) -> float:
    """R_r [N] of the prior at the static load."""
    return contact_of(prior, vehicle).R_r


def patch_from_contact(soil: Soil, vehicle: VehicleParams, contact: Contact) -> ContactPatch:
    """The :class:`ContactPatch` of ``soil`` (built by :func:`soil_from_contact` from
    ``contact``) at the static load, without the sinkage root search: the closed form of
    the module docstring gives z. Equal to ``ContactModel(soil, wheel).patch(Fn)`` to
    rounding (tested)."""
    R = vehicle.radius
    D = 2.0 * R
    w = vehicle.width
    Fn = vehicle.normal_load
    z, l, _ = _geometry(soil, vehicle, min(max(contact.R_r, 0.0), rr_bounds(soil, vehicle)[1]))
    F_m = max_shear_force(l, w, soil.c, soil.phi, Fn)
    lam = l / soil.K
    return ContactPatch(
        Fn=Fn, z=z, l=l, r=min(w, l),
        R_r=compaction_resistance(z, D, w, soil.n, soil.k_c, soil.k_phi),
        F_m=F_m, F_tmax=janosi_traction(1.0, F_m, lam)[0], l_over_K=lam,
        mu_ls=soil.mu_ls, d_ls=soil.d_ls,
    )
