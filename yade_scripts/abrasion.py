"""The abrasion engine: energy-based sub-particle abrasion of the bonded concrete invert
(Fukuda & Fukuoka, section 3; DESIGN.md step 4).

Physics.  Every contact touching a concrete sphere loses mechanical energy
    dE_ij = f_c,i . (v_j - v_i) dt                                   (eq. 11)
(contact-point velocities, rotation included, full contact force: spring, dashpot and
slider).  Each partner books 0.5 beta dE_ij into its running sum E_i; negative steps count,
so the sum over a collision is the loss.  A concrete sphere's fracture rate is
    gamma_f = C_w E_i / V_i, capped to [0, 1]                        (eq. 10)
its tensile strength sigma_t = (1 - gamma_f) sigma_t0 (eq. 2) and the limits of its bonds
follow `bonds.py` (eqs. 3, 4).  YADE's law breaks a bond over its limit; a sphere that
had bonds and has none left is a free fragment.

Discrete form.  YADE's Law2 applies -F to id1 and +F to id2 (F = normal + shear force,
viscous part included) and `incidentVel(I, False)` = v2c - v1c, so eq. 11 is
dE = -F . (v2c - v1c) dt.  Leapfrog gives F_n and v_{n-1/2} before NewtonIntegrator;
a one-sided product is biased by about the peak elastic energy per collision
(YADE-NOTES section 3), and the single-pass trapezoid 1/2 (F_{n-1} + F_n) . v_{n-1/2}
still misses boundary terms F . v dt where a contact starts or ends (0.4 % of a dashpot
impact, measured).  The engine runs just before NewtonIntegrator and books, one step late,
    dE_n = -F_n . 1/2 ((v2c - v1c)_{n-1/2} + (v2c - v1c)_{n+1/2}) dt           (1)
(plus the same with moments M_n and w2 - w1 for contacts that carry moments), with F_n and
(v2c - v1c)_{n-1/2} cached per contact: the kinetic energy the leapfrog itself takes from
the two bodies, so a collision books what the integrator dissipates (measured to 8e-5 for
a dashpot impact; what is left is the last step of a contact, closed to O(dt^2)).
Energies count from the first step after `install`.

Cost design (measured in bench/bench_abrasion.py).  Contacts fall in three kinds:
 * moving contacts (gravel, walls, fragments and other concrete spheres without intact
   bonds, and broken bonds, on concrete): eq. (1)
   every step, in Python, over a cached list rebuilt whenever the collider has run
   (collider.numAction changed: only then can new potential interactions appear; a
   potential interaction that becomes real later is already in the list because the
   list holds potential ones too) or the bonds changed.  Pairs of two fixed bodies are
   left out: their relative velocity is zero, so dE = 0 exactly.
 * intact bonds between concrete spheres: a fragile CohFrictPhys bond is a linear
   elastic spring (no dashpot, no slip: it breaks instead), so the time integral of its
   F . du is the change of its stored energy
       U = 1/2 Fn^2/kn + 1/2 |Fs|^2/ks + 1/2 |Mb|^2/kr + 1/2 |Mt|^2/ktw,
   a state function.  The engine samples U every `bond_scan_period_steps` steps
   (a pass over all bonds) instead of integrating 10^5 bonds every step; the running sum
   of the bond is U(now) - U(install).  (Eq. (1) summed over a discrete linear spring is
   U to within |F| |dv| dt, an offset that does not accumulate; tests measure 0.3 %.)  Bonds near their limit (load ratio at the last
   scan >= `watch_load_ratio`) and bonds weakened since the last scan are sampled every
   step, so a bond that breaks has booked the energy it stored one step before breaking,
   which is what eq. (1) books for it: the stored energy is lost to the fracture.  A bond
   that breaks while not watched books the energy of a force at its limit (YADE breaks
   it at the first step its trial force passes the limit we set); such breaks are
   counted (`unwatched_breaks`).
 * a broken bond whose spheres still touch becomes a moving contact (it can slide).
The phys and geom wrappers of every listed contact and bond are fetched once and reused
while the interaction's iterMadeReal is unchanged (YADE makes them only when it makes the
interaction real, which sets iterMadeReal to that iteration, and drops them only in
Interaction::reset, which sets -1); iterMadeReal < 0 is the test for a potential one.
Per step the cost is Python's reads through boost (0.05-0.4 us each, 2-3 x that on the
cold caches the DEM step leaves), so the engine reads as little as it can, in as few passes:
one sweep of iterMadeReal over the listed contacts; over the real ones (kept with their
F_n, dv_{n-1/2} as numpy rows aligned with that subset while it does not change) one
generator reading normalForce + shearForce and incidentVel into np.fromiter; the booking
sums into the spheres the list touches, and only spheres whose energy changed are checked
for a strength update.  A bond scan is one pass (a generator) reading iterMadeReal,
cohesionBroken, penetrationDepth (Fn = kn * penetrationDepth for a fragile bond) and
|Fs|^2; a pass per attribute costs 1.5 x as much (with 47 k bonds the cost is touching
each bond's objects).  Nothing made per step outlives the step in an object Python's collector
tracks: minieigen vectors kept from one step to the next (2,000 of them) and a scan's list
of 47 k tuples were promoted and set off full collections over the ~300 k wrappers the
caches hold, 0.6-0.8 ms per step (measured, bench_abrasion prints the collector's time).
Measured and not taken: finding the real contacts with O.interactions.withBody of the
stones (1.1 ms in place against 1.0 ms for the sweep, plus 0.5 ms to map them back to
rows); skipping listed pairs that cannot touch before the collider runs again (from the
bounds' refPos and sweepLength: 931 of 3,861 on the bench, too few to pay); a gap test
reading the moving ends' positions each step and bounding bonded concrete by the verlet
distance (it rules out all 2,861 potential contacts of the bench, exactly, but its numpy
work costs what the sweep saves: 0.20 ms + 0.08 ms for the live reads against 0.27 ms hot,
3.53 against 3.64 ms contact loop in place, idle); spreading
the bond scan over the steps of a period (each bond costs the same read, so the mean
stays; only the spike per period goes); a PyRunner with iterPeriod > 1 (eq. 1 needs
every step; the every-step PyRunner itself costs ~15 us).
Measured on the project's invert (bench/bench_abrasion.py: 20,000 spheres, 47 k bonds,
1,000 sliding gravel contacts among 3,861 listed, 1 thread, shared 2-core machine at load
average 7-8, where every call costs ~1.6-2 x its idle time): engine.step 5.8 ms per step in
place (contact loop 4.9, bond scans 0.55 at a period of 100, booking and checks 0.3)
against a DEM step of 32.6 ms CPU, an overhead of 18 % (23 % at a period of 50); before
these changes, 23 % on a nearly idle machine (4.6 ms against 19.5).
Strength follows gamma_f: the limits of a sphere's bonds are rewritten whenever its
gamma_f has moved by more than `strength_update_tol` since they were last set (checked
every step for the spheres whose energy moving contacts or watched bonds changed, and for
all spheres at every bond scan), so a limit is never more than tol * sigma_t0 A too high.

Abraded volume.  Sum over bonded spheres of gamma_f V (the energy part, = C_w times the
booked energy that is not excluded, to round-off) plus, for detached spheres, the whole
sphere volume.  Energy booked beyond gamma_f = 1 (or below 0), or after detachment, is
reported as excluded energy.

State.  All per-sphere and per-contact state lives in numpy arrays; `state_dict()` /
`load_state_dict()` give them to a checkpoint, and the engine writes them into
`O.tags[label]` (a string) before every `O.save`, so a plain `O.save`/`O.load` followed by
`attach(label)` continues bitwise identically.
"""
import base64
import dataclasses
import io
import itertools
import json
import math
import sys

import numpy as np

from . import bonds

from yade.minieigenHP import Vector3
from yade.wrapper import CohFrictPhys

_ENGINES = {}
_RUNNER_FUNCTION_NAME = "_yade_scripts_abrasion_step"
_ZERO = Vector3(0.0, 0.0, 0.0)
_ZERO_STATE = (_ZERO, _ZERO, _ZERO, _ZERO)   # (F_n, M_n, dv_{n-1/2}, dw_{n-1/2}) of a contact not touching
_NO_SPHERES = np.zeros(0, dtype=np.int64)
_NEVER_REAL = -2    # below any Interaction.iterMadeReal (-1 while potential, else the iteration it became real)


@dataclasses.dataclass(frozen=True)
class AbrasionParams:
    """Parameters of the abrasion model (defaults: the paper's section 4.1)."""

    abrasion_coeff_m3_per_j: float = 1.1e-7
    tensile_strength0_pa: float = 2.7e6
    acceleration_beta: float = 4800.0
    bond_scan_period_steps: int = 50
    watch_load_ratio: float = 0.5
    strength_update_tol: float = 1e-3
    label: str = "abrasion"

    def __post_init__(self):
        for name in ("abrasion_coeff_m3_per_j", "tensile_strength0_pa", "acceleration_beta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"AbrasionParams.{name} must be a positive finite number, got {value!r}")
        if not (isinstance(self.bond_scan_period_steps, int) and self.bond_scan_period_steps >= 1):
            raise ValueError(f"AbrasionParams.bond_scan_period_steps must be an integer >= 1, got {self.bond_scan_period_steps!r}")
        if not (0.0 < self.watch_load_ratio <= 1.0):
            raise ValueError(f"AbrasionParams.watch_load_ratio must be in (0, 1], got {self.watch_load_ratio!r}")
        if not (0.0 < self.strength_update_tol < 1.0):
            raise ValueError(f"AbrasionParams.strength_update_tol must be in (0, 1), got {self.strength_update_tol!r}")
        if not (isinstance(self.label, str) and self.label.isidentifier()):
            raise ValueError(f"AbrasionParams.label must be a Python identifier, got {self.label!r}")


def stored_bond_energy_j(fn2_n2, fs2_n2, mb2_nm2, mt2_nm2, kn_n_per_m, ks_n_per_m, kr_nm_per_rad, ktw_nm_per_rad):
    """U = 1/2 Fn^2/kn + 1/2 Fs^2/ks + 1/2 Mb^2/kr + 1/2 Mt^2/ktw of linear bonds (squared
    magnitudes in); a moment term whose stiffness is 0 carries no moment and counts 0."""
    kr = np.asarray(kr_nm_per_rad, dtype=float)
    ktw = np.asarray(ktw_nm_per_rad, dtype=float)
    u_rot = np.where(kr > 0, 0.5 * np.asarray(mb2_nm2) / np.where(kr > 0, kr, 1.0), 0.0)
    u_tw = np.where(ktw > 0, 0.5 * np.asarray(mt2_nm2) / np.where(ktw > 0, ktw, 1.0), 0.0)
    return 0.5 * np.asarray(fn2_n2) / kn_n_per_m + 0.5 * np.asarray(fs2_n2) / ks_n_per_m + u_rot + u_tw


def effective_energy_j(energy_j, volume_m3, abrasion_coeff_m3_per_j):
    """The booked energy that abrades: E clipped to [0, V / C_w] (gamma_f in [0, 1])."""
    return np.clip(energy_j, 0.0, np.asarray(volume_m3) / abrasion_coeff_m3_per_j)


def _load_ratio(fn_signed_n, fs_n, normal_adhesion_n, shear_adhesion_n, tan_phi):
    """Load ratio of bonds against the paper's yield surface (tension cut-off, Mohr-Coulomb):
    max(-Fn / f_n, |Fs| / (f_s + Fn tan phi)), Fn > 0 in compression."""
    tension = np.where(normal_adhesion_n > 0, -fn_signed_n / np.where(normal_adhesion_n > 0, normal_adhesion_n, 1.0),
                       np.where(fn_signed_n < 0, np.inf, 0.0))
    shear_cap = shear_adhesion_n + fn_signed_n * tan_phi
    shear = np.where(shear_cap > 0, fs_n / np.where(shear_cap > 0, shear_cap, 1.0), np.inf)
    return np.maximum(tension, shear)


class AbrasionEngine:
    """Per-sphere energy bookkeeping and strength reduction of the concrete spheres.

    Create it with `install(concrete_ids, params)` once the bonds exist
    (invert_builder.build_invert makes them at once; a setCohesionNow scene after its first
    step); re-attach it after `O.load` with `attach(label)`.
    """

    def __init__(self, concrete_ids, params, omega):
        self.params = params
        self._O = omega
        ids = np.asarray(concrete_ids, dtype=np.int64)
        if ids.ndim != 1 or ids.size == 0:
            raise ValueError("concrete_ids must be a non-empty 1-D sequence of body ids")
        if np.unique(ids).size != ids.size:
            raise ValueError("concrete_ids contains repeated body ids")
        self.concrete_ids = ids
        self._index_of_id = np.full(max(len(omega.bodies), int(ids.max()) + 1), -1, dtype=np.int64)
        self._index_of_id[ids] = np.arange(ids.size)
        n = ids.size
        self.radius_m = np.empty(n)
        self.xy0_m = np.empty((n, 2))
        for k, bid in enumerate(ids.tolist()):
            body = omega.bodies[bid]
            if body is None or not hasattr(body.shape, "radius"):
                raise ValueError(f"concrete_ids: body {bid} is not a sphere")
            self.radius_m[k] = body.shape.radius
            self.xy0_m[k] = (body.state.pos[0], body.state.pos[1])
        self.volume_m3 = 4.0 / 3.0 * math.pi * self.radius_m**3
        self.energy_contact_j = np.zeros(n)
        self.detached = np.zeros(n, dtype=bool)
        self.energy_eff_at_detach_j = np.zeros(n)
        self.gamma_applied = np.zeros(n)
        self.unwatched_breaks = 0
        self.on_detach = None
        self._seed_prev = {}
        self._contact_keys = []
        self._set_prev_states([])
        self._energy_bond_cache = None
        self._last_scan_iter = -1
        self._collider_actions = -1
        self._n_bodies_seen = -1
        self._dt_s = omega.dt

    # ---------- construction ----------
    def _find_bonds(self):
        """Every intact CohFrictPhys bond between two concrete spheres, as (id1, id2) pairs."""
        idx = self._index_of_id
        pairs = []
        for I in self._O.interactions:
            i1, i2 = I.id1, I.id2
            if i1 < idx.size and i2 < idx.size and idx[i1] >= 0 and idx[i2] >= 0:
                p = I.phys
                if hasattr(p, "cohesionBroken") and not p.cohesionBroken:
                    pairs.append((i1, i2))
        return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)

    def _bind_bonds(self, pairs):
        """Cache the Interaction wrappers and constant stiffnesses of the bonds."""
        self.bond_pairs = pairs
        self._bond_k1 = self._index_of_id[pairs[:, 0]]
        self._bond_k2 = self._index_of_id[pairs[:, 1]]
        self._bond_inters = [self._O.interactions[int(a), int(b)] for a, b in pairs.tolist()]
        nb = len(pairs)
        # (Interaction, phys, geom) wrappers of each bond, valid while I.iterMadeReal equals the
        # cached iteration: YADE creates phys and geom when it makes an interaction real
        # (InteractionLoop sets iterMadeReal = iter) and drops them only in Interaction::reset
        # (iterMadeReal = -1), so iterMadeReal >= 0 means real and an unchanged value means the
        # same phys and geom.  A wrapper keeps its C++ object alive, so reading a stale one is
        # safe (its values are then discarded).
        self._bond_wrap = [None] * nb
        self._bond_born = np.full(nb, _NEVER_REAL, dtype=np.int64)
        self._bond_kn = np.empty(nb)
        self._bond_ks = np.empty(nb)
        self._bond_kr = np.zeros(nb)
        self._bond_ktw = np.zeros(nb)
        self._bond_tanphi = np.empty(nb)
        self._bond_moments = np.zeros(nb, dtype=bool)
        for b, I in enumerate(self._bond_inters):
            if I.isReal and I.iterMadeReal < 0:
                raise RuntimeError(f"bond {I.id1}-{I.id2} is real with iterMadeReal < 0: the engine's wrapper cache "
                                   "relies on YADE setting iterMadeReal when it makes an interaction real")
            p = I.phys
            if not p.fragile:
                raise ValueError(f"bond {I.id1}-{I.id2} is not fragile: the engine books a bond's energy as the stored "
                                 "energy of a linear spring that breaks instead of yielding (CohFrictMat fragile=True)")
            self._bond_wrap[b] = (I, p, I.geom)
            self._bond_born[b] = I.iterMadeReal
            self._bond_kn[b], self._bond_ks[b] = p.kn, p.ks
            self._bond_tanphi[b] = p.tangensOfFrictionAngle
            if p.momentRotationLaw:
                self._bond_moments[b] = True
                self._bond_kr[b], self._bond_ktw[b] = p.kr, p.ktw
        self._bond_rmin_m = np.minimum(self.radius_m[self._bond_k1], self.radius_m[self._bond_k2])
        # CSR list of the bonds of each sphere, for strength updates.
        ends = np.concatenate([self._bond_k1, self._bond_k2])
        order = np.argsort(ends, kind="stable")
        self._sphere_bonds = np.concatenate([np.arange(nb), np.arange(nb)])[order]
        self._sphere_bond_start = np.searchsorted(ends[order], np.arange(self.concrete_ids.size + 1))
        self.had_bonds = np.diff(self._sphere_bond_start) > 0
        self._intact_pairs = set(map(tuple, pairs.tolist()))

    def _initial_bond_state(self):
        nb = len(self.bond_pairs)
        self.bond_intact = np.ones(nb, dtype=bool)
        self.bond_energy0_j, _, self._bond_fs2_last = self._bond_energies(np.arange(nb))
        self.bond_energy_last_j = self.bond_energy0_j.copy()
        self.bond_watched = np.zeros(nb, dtype=bool)
        self._bond_limit_set_n = np.full(nb, np.inf)
        self._find_bondless()

    # ---------- bond sampling ----------
    def _bond_energies(self, which):
        """Stored energy and load ratio of bonds `which`; a bond found broken gets NaN.

        One list comprehension over the bonds reads iterMadeReal, cohesionBroken, the overlap
        and |Fs|^2 of each: a single pass, because with 10^4-10^5 bonds the cost is touching
        each bond's objects (two passes cost nearly twice one).  The normal force of a fragile
        bond is Fn = kn * penetrationDepth exactly (Law2_ScGeom6D_CohFrictPhys_CohesionMoment:
        Fn = kn (un - unp), and unp stays 0 because a fragile bond breaks where it would yield;
        normalForce = Fn n), and one float read costs less than normalForce . normal."""
        wrap, born = self._bond_wrap, self._bond_born
        m = which.size
        # A generator, not a list: each 4-tuple dies before the next is made, so a scan leaves
        # nothing for Python's collector to promote (a list of 47 k tuples would trigger full
        # collections over every cached wrapper).
        vals = np.fromiter(itertools.chain.from_iterable(
            (I.iterMadeReal, p.cohesionBroken, g.penetrationDepth, p.shearForce.squaredNorm())
            for I, p, g in [wrap[b] for b in which.tolist()]), dtype=float, count=4 * m).reshape(m, 4)
        made = vals[:, 0].astype(np.int64)
        stale = np.flatnonzero((made >= 0) & (made != born[which]))
        for j in stale.tolist():     # made real again since cached: new phys and geom
            b = int(which[j])
            I = self._bond_inters[b]
            p, g = I.phys, I.geom
            wrap[b] = (I, p, g)
            born[b] = made[j]
            vals[j, 1:] = (p.cohesionBroken, g.penetrationDepth, p.shearForce.squaredNorm())
        ok = (made >= 0) & (vals[:, 1] == 0.0)
        fn = np.where(ok, self._bond_kn[which] * vals[:, 2], math.nan)
        fs2 = np.where(ok, vals[:, 3], 0.0)
        mb2 = np.zeros(m)
        mt2 = np.zeros(m)
        with_moments = np.flatnonzero(ok & self._bond_moments[which])
        if with_moments.size:
            mom_phys = [wrap[b][1] for b in which[with_moments].tolist()]
            mb2[with_moments] = [p.moment_bending.squaredNorm() for p in mom_phys]
            mt2[with_moments] = [p.moment_twist.squaredNorm() for p in mom_phys]
        energy = stored_bond_energy_j(fn**2, fs2, mb2, mt2, self._bond_kn[which], self._bond_ks[which],
                                      self._bond_kr[which], self._bond_ktw[which])
        limit_n = self._bond_limit_n(which)
        ratio = _load_ratio(fn, np.sqrt(fs2), limit_n, limit_n * self._bond_tanphi[which],
                                         self._bond_tanphi[which])
        return energy, ratio, fs2

    def _bond_limit_n(self, which):
        sigma = bonds.tensile_strength_pa(self.params.tensile_strength0_pa, self.gamma_applied)
        return bonds.bond_tensile_limit_n(sigma[self._bond_k1[which]], sigma[self._bond_k2[which]], self._bond_rmin_m[which])

    def _sample_bonds(self, which):
        """Refresh the stored energy of bonds `which`; those found broken keep their last
        sample (the energy lost to fracture) and leave the intact set."""
        energy, ratio, fs2 = self._bond_energies(which)
        broken = np.isnan(energy)
        if broken.any():
            newly = which[broken]
            for b in newly.tolist():
                I = self._bond_inters[b]
                shear_break = I.isReal
                if shear_break:   # the contact goes on, frictional; seed its F_{n-1}
                    p = I.phys
                    if p.momentRotationLaw:
                        dw = self._O.bodies[I.id2].state.angVel - self._O.bodies[I.id1].state.angVel
                        mom = p.moment_bending + p.moment_twist
                    else:
                        dw = mom = _ZERO
                    self._seed_prev[(I.id1, I.id2)] = (p.normalForce + p.shearForce, mom,
                                                       I.geom.incidentVel(I, False), dw)
                if not self.bond_watched[b]:
                    self.bond_energy_last_j[b] = self._energy_at_unwatched_break(b, I, shear_break)
                    self._energy_bond_cache = None
                    self.unwatched_breaks += 1
            self.bond_intact[newly] = False
            self._intact_pairs.difference_update(map(tuple, self.bond_pairs[newly].tolist()))
            self.bond_watched[newly] = False
            self._contacts_dirty = True
        ok = which[~broken]
        if self._energy_bond_cache is not None and ok.size < 0.05 * self.bond_energy_last_j.size:
            # Few bonds (the watch list): update the per-sphere sums in place.
            share = 0.5 * self.params.acceleration_beta * (energy[~broken] - self.bond_energy_last_j[ok])
            np.add.at(self._energy_bond_cache, self._bond_k1[ok], share)
            np.add.at(self._energy_bond_cache, self._bond_k2[ok], share)
        else:
            self._energy_bond_cache = None
        self.bond_energy_last_j[ok] = energy[~broken]
        self._bond_fs2_last[ok] = fs2[~broken]
        return ok, ratio[~broken]

    def _energy_at_unwatched_break(self, b, interaction, shear_break):
        """Stored energy of bond b when it broke, for a bond not sampled in the step before:
        YADE breaks a bond at the first step its trial force passes the yield surface, so
        the force at break is the limit we set, to within one step's increment.
        Tension cut-off: 1/2 f_b^2/kn + the last sampled shear energy.  Shear (Mohr-Coulomb,
        the contact survives): 1/2 Fn^2/kn + 1/2 (f_s + Fn tan phi)^2/ks with Fn read now."""
        kn, ks, tan_phi = self._bond_kn[b], self._bond_ks[b], self._bond_tanphi[b]
        limit_n = self._bond_limit_set_n[b]
        if shear_break:
            fn = interaction.phys.normalForce.dot(interaction.geom.normal)
            fs = max(limit_n * tan_phi + fn * tan_phi, 0.0)
            return 0.5 * fn**2 / kn + 0.5 * fs**2 / ks
        return 0.5 * limit_n**2 / kn + 0.5 * self._bond_fs2_last[b] / ks

    def _scan_bonds(self):
        intact = np.flatnonzero(self.bond_intact)
        ok, ratio = self._sample_bonds(intact)
        self.bond_watched[:] = False
        self.bond_watched[ok[ratio >= self.params.watch_load_ratio]] = True
        self._watch_list = np.flatnonzero(self.bond_watched)
        self._update_detached()
        self._last_scan_iter = self._O.iter

    def _update_detached(self):
        """A sphere that had bonds and has no intact one left is a free fragment: its
        abraded energy freezes and its contacts become moving contacts."""
        self._find_bondless()
        newly = np.flatnonzero(self.had_bonds & self._bondless & ~self.detached)
        if newly.size:
            eff = effective_energy_j(self.energy_j()[newly], self.volume_m3[newly], self.params.abrasion_coeff_m3_per_j)
            self.energy_eff_at_detach_j[newly] = eff
            self.detached[newly] = True
            self._contacts_dirty = True
            if self.on_detach is not None:
                self.on_detach(self.concrete_ids[newly].tolist())

    def _find_bondless(self):
        n_intact = np.bincount(self._bond_k1[self.bond_intact], minlength=self.concrete_ids.size) + \
            np.bincount(self._bond_k2[self.bond_intact], minlength=self.concrete_ids.size)
        self._bondless = n_intact == 0

    # ---------- moving contacts ----------
    def _rebuild_contacts(self):
        """Cache every interaction (potential ones too) that touches a concrete sphere and
        is not an intact bond, except pairs of two fixed bodies; keep F_{n-1} of the
        contacts already cached."""
        O = self._O
        idx = self._index_of_id
        if len(O.bodies) != self._n_bodies_seen:
            if len(O.bodies) > idx.size:
                grown = np.full(len(O.bodies), -1, dtype=np.int64)
                grown[: idx.size] = idx
                self._index_of_id = idx = grown
            concrete = np.zeros(len(O.bodies), dtype=bool)
            concrete[self.concrete_ids] = True
            self._other_ids = [b.id for b in O.bodies if b is not None and not b.isClump and not concrete[b.id]]
            self._n_bodies_seen = len(O.bodies)
        intact_pairs = self._intact_pairs
        fixed_body = {}

        def is_fixed(bid):
            if bid not in fixed_body:
                body = O.bodies[bid]
                fixed_body[bid] = body is not None and body.dynamic is False
            return fixed_body[bid]

        seen = set()
        # Everything but intact bonds is a moving contact: the contacts of every non-concrete
        # body and of every concrete sphere without intact bonds (a fragment, or one that had
        # none), and the broken bonds, found from their ends.
        movers = self._other_ids + self.concrete_ids[self._bondless].tolist()
        broken_ends = np.concatenate([self._bond_k1[~self.bond_intact], self._bond_k2[~self.bond_intact]])
        movers += self.concrete_ids[np.unique(broken_ends)].tolist()
        new_inters, new_k1, new_k2, new_keys = [], [], [], []
        for m in movers:
            for I in O.interactions.withBodyAll(m):
                key = (I.id1, I.id2)
                if key in seen or key in intact_pairs:
                    continue
                seen.add(key)
                k1 = idx[key[0]] if key[0] < idx.size else -1
                k2 = idx[key[1]] if key[1] < idx.size else -1
                if k1 < 0 and k2 < 0:
                    continue
                if is_fixed(key[0]) and is_fixed(key[1]):
                    continue
                new_inters.append(I)
                new_k1.append(k1)
                new_k2.append(k2)
                new_keys.append(key)
        old_prev = dict(zip(self._contact_keys, self._prev_states()))
        old_prev.update(self._seed_prev)
        self._seed_prev = {}
        self._contact_inters = new_inters
        n_new = len(new_inters)
        # (phys, geom, Interaction) of each contact, cached while iterMadeReal is unchanged (see _bind_bonds).
        self._contact_wrap = [None] * n_new
        self._contact_born = np.full(n_new, _NEVER_REAL, dtype=np.int64)
        self._contact_moments = np.zeros(n_new, dtype=bool)
        self._contact_keys = new_keys
        self._set_prev_states([old_prev.get(k, _ZERO_STATE) for k in new_keys])
        self._contact_k1 = np.array(new_k1, dtype=np.int64)
        self._contact_k2 = np.array(new_k2, dtype=np.int64)
        ends = np.concatenate([self._contact_k1, self._contact_k2])
        self._active_spheres = np.unique(ends[ends >= 0])
        # For the booking: each (contact row, concrete end) pair, the end as an index into
        # _active_spheres, so that a step sums into a short array instead of all spheres.
        rows = np.concatenate([np.arange(n_new), np.arange(n_new)])
        has_concrete = ends >= 0
        self._book_rows = rows[has_concrete]
        self._book_local = np.searchsorted(self._active_spheres, ends[has_concrete])
        self._contacts_dirty = False

    def _contact_work(self):
        """Eq. (1) over the cached moving contacts; returns dE per contact (J) booked now.

        Run before NewtonIntegrator of step n+1, it sees F_{n+1} and v_{n+1/2} and books the
        previous step's force with the leapfrog's own velocity average,
            dE_n = -F_n . 1/2 ((v2c - v1c)_{n-1/2} + (v2c - v1c)_{n+1/2}) dt,
        (F_n and (v2c - v1c)_{n-1/2} cached per contact; moments likewise), which is the kinetic
        energy the leapfrog takes from the two bodies: 1/2 m (v_{n+1/2}^2 - v_{n-1/2}^2) =
        F_n . 1/2 (v_{n-1/2} + v_{n+1/2}) dt.  A contact that ended this step closes its last
        force with (v2c - v1c)_{n-1/2} for both halves (an O(dt^2) error of a force at separation).

        Every law used here keeps its full force, dashpot included, in normalForce +
        shearForce (FrictViscoPM.cpp: normalForce -= normalViscous); only CohFrictPhys
        carries moments.

        Cost: one sweep of iterMadeReal over the list finds the real contacts; the previous
        states (F_n, dv_{n-1/2}) are numpy rows kept aligned with that real subset, so while it
        does not change (most steps) the step is one generator over the real contacts feeding
        np.fromiter.  Floats in numpy rather than minieigen vectors kept from step to step
        (cheaper to multiply, measured, but each one is an object Python's collector tracks:
        2,000 of them surviving every step got promoted and set off full collections over the
        ~300 k wrapper objects of the caches, ~0.6 ms per step)."""
        inters = self._contact_inters
        n = len(inters)
        de = np.zeros(n)
        if n == 0:
            return de
        dt = self._O.dt
        half_dt = 0.5 * dt
        zero = _ZERO
        made = np.fromiter([I.iterMadeReal for I in inters], dtype=np.int64, count=n)
        real = np.flatnonzero(made >= 0)
        stale = real[made[real] != self._contact_born[real]]
        if stale.size:
            self._refetch_contacts(stale, made)
        if stale.size or self._live_sel is None or not np.array_equal(real, self._live_rows):
            prev_f, prev_dv = self._realign_live(real, de, dt)
            wrap = self._contact_wrap
            self._live_sel = [wrap[k] for k in real.tolist()]
        else:
            prev_f, prev_dv = self._live_f, self._live_dv
        sel = self._live_sel
        m = len(sel)
        now = np.fromiter(itertools.chain.from_iterable(
            (p.normalForce + p.shearForce).__getinitargs__() + g.incidentVel(I, False).__getinitargs__()
            for p, g, I in sel), dtype=float, count=6 * m).reshape(m, 6)
        f_now, dv_now = now[:, :3], now[:, 3:]
        de[real] = np.sum(prev_f * (prev_dv + dv_now), axis=1) * -half_dt
        self._live_f, self._live_dv = f_now, dv_now
        if self._contact_moments[real].any():
            self._moment_work(real, de, half_dt, zero)
        return de

    def _refetch_contacts(self, rows, made):
        """Fetch phys and geom of contacts made real since they were cached (new wrappers)."""
        inters, wrap = self._contact_inters, self._contact_wrap
        for k in rows.tolist():
            I = inters[k]
            p = I.phys
            wrap[k] = (p, I.geom, I)
            self._contact_moments[k] = p.__class__ is CohFrictPhys and p.momentRotationLaw
        self._contact_born[rows] = made[rows]

    def _realign_live(self, real, de, dt):
        """The real set changed: close the contacts that ended (their last force with
        (v2c - v1c)_{n-1/2} for both halves, moments likewise) into `de`, and return
        F_n, dv_{n-1/2} aligned with the new real rows (zero for a new contact)."""
        old_rows, old_f, old_dv = self._live_rows, self._live_f, self._live_dv
        pos = np.searchsorted(old_rows, real)
        found = pos < old_rows.size
        found[found] = old_rows[pos[found]] == real[found]
        prev_f = np.zeros((real.size, 3))
        prev_dv = np.zeros((real.size, 3))
        prev_f[found] = old_f[pos[found]]
        prev_dv[found] = old_dv[pos[found]]
        ended = np.flatnonzero(~np.isin(old_rows, real, assume_unique=True))
        de[old_rows[ended]] = np.sum(old_f[ended] * old_dv[ended], axis=1) * -dt
        prev_mom = self._prev_mom
        for k in old_rows[ended].tolist():
            if k in prev_mom:
                m_prev, dw_prev = prev_mom.pop(k)
                de[k] -= m_prev.dot(dw_prev) * dt
        self._live_rows = real
        return prev_f, prev_dv

    def _moment_work(self, real, de, half_dt, zero):
        """The moment part of eq. (1) for the real contacts that carry moments:
        Law2_ScGeom6D_CohFrictPhys_CohesionMoment puts -M on id1 and +M on id2."""
        bodies = self._O.bodies
        prev_mom = self._prev_mom
        wrap = self._contact_wrap
        for k in real[self._contact_moments[real]].tolist():
            p, g, I = wrap[k]
            mom = p.moment_bending + p.moment_twist
            dw = bodies[I.id2].state.angVel - bodies[I.id1].state.angVel
            m_prev, dw_prev = prev_mom.get(k, (zero, zero))
            de[k] -= m_prev.dot(dw_prev + dw) * half_dt
            prev_mom[k] = (mom, dw)

    def _prev_states(self):
        """(F_n, M_n, dv_{n-1/2}, dw_{n-1/2}) of every cached contact, in list order (F_n and
        dv_{n-1/2} as numpy rows, the moment pair as minieigen vectors)."""
        states = [_ZERO_STATE] * len(self._contact_keys)
        for k, f, dv in zip(self._live_rows.tolist(), self._live_f, self._live_dv):
            mom, dw = self._prev_mom.get(k, (_ZERO, _ZERO))
            states[k] = (f, mom, dv, dw)
        return states

    def _set_prev_states(self, states):
        """Make the contacts whose state is not _ZERO_STATE the live rows, as if they had
        been real at the last step (F_n and dv_{n-1/2} may be numpy rows or minieigen vectors)."""
        live = [k for k, st in enumerate(states) if st is not _ZERO_STATE]
        self._live_rows = np.array(live, dtype=np.int64)
        self._live_f = np.array([tuple(states[k][0]) for k in live], dtype=float).reshape(-1, 3)
        self._live_dv = np.array([tuple(states[k][2]) for k in live], dtype=float).reshape(-1, 3)
        self._live_sel = None
        self._prev_mom = {k: (states[k][1], states[k][3]) for k in live if states[k][1] is not _ZERO}

    def bodies_erased(self):
        """Call after erasing bodies from the scene (stones that left the reach): the cached contacts
        are rebuilt before the next step, so none refers to an erased body.  A contact of an erased
        body on concrete loses its last step's work (an O(dt) sliver of one contact)."""
        self._contacts_dirty = True
        self._n_bodies_seen = -1        # the list of non-concrete bodies must be read anew

    # ---------- the step ----------
    def step(self):
        """Called by the engine's PyRunner every step, between InteractionLoop and NewtonIntegrator."""
        O = self._O
        collider_actions = self._collider.numAction if self._collider is not None else 0
        if collider_actions != self._collider_actions or self._contacts_dirty:
            self._rebuild_contacts()
            self._collider_actions = collider_actions
        de = self._contact_work()
        changed = _NO_SPHERES
        if de.size:
            book = 0.5 * self.params.acceleration_beta * de
            active = self._active_spheres
            booked = np.bincount(self._book_local, weights=book[self._book_rows], minlength=active.size)
            self.energy_contact_j[active] += booked
            changed = active[booked != 0.0]
        if O.iter - self._last_scan_iter >= self.params.bond_scan_period_steps:
            self._scan_bonds()
            drift = np.abs(self.gamma_f() - self.gamma_applied) > self.params.strength_update_tol
            self._apply_strength(np.flatnonzero(drift & ~self.detached))
        else:
            if self._watch_list.size:
                self._sample_bonds(self._watch_list)
                self._watch_list = self._watch_list[self.bond_intact[self._watch_list]]
            # Between scans gamma_f changes only on the spheres whose energy this step changed
            # (those booked by moving contacts, and the ends of watched bonds); every other sphere
            # was checked when its energy last changed.
            active = changed
            if self._watch_list.size:
                active = np.union1d(active, np.concatenate([self._bond_k1[self._watch_list],
                                                            self._bond_k2[self._watch_list]]))
            drift = np.abs(self._gamma_of(active) - self.gamma_applied[active]) > self.params.strength_update_tol
            self._apply_strength(active[drift & ~self.detached[active]])
        if self._contacts_dirty:
            self._rebuild_contacts()

    def _apply_strength(self, spheres, watch_weakened=True):
        """Rewrite the limits of every intact bond of `spheres` from the current gamma_f;
        the bonds this weakens are watched until the next scan."""
        if spheres.size == 0:
            return
        self.gamma_applied[spheres] = self.gamma_f()[spheres]
        starts, stops = self._sphere_bond_start[spheres], self._sphere_bond_start[spheres + 1]
        which = np.unique(np.concatenate([self._sphere_bonds[a:b] for a, b in zip(starts.tolist(), stops.tolist())]))
        which = which[self.bond_intact[which]]
        if which.size == 0:
            return
        limit_n = self._bond_limit_n(which)
        shear_n = bonds.bond_shear_adhesion_n(limit_n, np.arctan(self._bond_tanphi[which]))
        inters = self._bond_inters
        for b, fn, fs in zip(which.tolist(), limit_n.tolist(), shear_n.tolist()):
            I = inters[b]
            if I.isReal:
                p = I.phys
                p.normalAdhesion = fn
                p.shearAdhesion = fs
        # A weakened bond may now be close to its limit: sample it every step until the
        # next scan, so that if it breaks its stored energy at break is known.
        weakened = which[limit_n < self._bond_limit_set_n[which]]
        self._bond_limit_set_n[which] = limit_n
        if watch_weakened and weakened.size:
            self.bond_watched[weakened] = True
            self._watch_list = np.flatnonzero(self.bond_watched)

    # ---------- what it exposes ----------
    def sample_bonds(self):
        """Sample every bond now; between scans the bond energies are up to
        bond_scan_period_steps old (watched bonds excepted)."""
        self._scan_bonds()

    def energy_bond_j(self):
        """Per sphere: 1/2 beta sum over its bonds of (stored energy at the last sample -
        stored energy at install)."""
        if self._energy_bond_cache is None:
            n = self.concrete_ids.size
            share = 0.5 * self.params.acceleration_beta * (self.bond_energy_last_j - self.bond_energy0_j)
            self._energy_bond_cache = np.bincount(self._bond_k1, weights=share, minlength=n) + \
                np.bincount(self._bond_k2, weights=share, minlength=n)
        return self._energy_bond_cache

    def energy_j(self):
        """Per concrete sphere: the running sum of 0.5 beta dE over its contacts (J)."""
        return self.energy_contact_j + self.energy_bond_j()

    def energy_effective_j(self):
        """Per sphere: the part of energy_j() that abrades (clipped at gamma_f = 1, frozen at detachment)."""
        eff = effective_energy_j(self.energy_j(), self.volume_m3, self.params.abrasion_coeff_m3_per_j)
        return np.where(self.detached, self.energy_eff_at_detach_j, eff)

    def excluded_energy_j(self):
        """Per sphere: booked energy outside the identity (beyond gamma_f = 1, below 0, after detachment)."""
        return self.energy_j() - self.energy_effective_j()

    def _gamma_of(self, spheres):
        """gamma_f of the spheres `spheres` only (the per-step strength check)."""
        energy = self.energy_contact_j[spheres] + self.energy_bond_j()[spheres]
        eff = effective_energy_j(energy, self.volume_m3[spheres], self.params.abrasion_coeff_m3_per_j)
        eff = np.where(self.detached[spheres], self.energy_eff_at_detach_j[spheres], eff)
        return self.params.abrasion_coeff_m3_per_j * eff / self.volume_m3[spheres]

    def gamma_f(self):
        """Per sphere fracture rate, C_w E_eff / V (eq. 10)."""
        return self.params.abrasion_coeff_m3_per_j * self.energy_effective_j() / self.volume_m3

    def bonded(self):
        """Per sphere: True unless it is a free fragment (had bonds, has none left)."""
        return ~self.detached

    def abraded_volume_energy_m3(self):
        """Sum of gamma_f V: equals C_w (sum E - excluded) to round-off."""
        return float(np.sum(self.gamma_f() * self.volume_m3))

    def detached_volume_m3(self):
        return float(np.sum(self.volume_m3[self.detached]))

    def abraded_volume_m3(self):
        """sum over bonded spheres of gamma_f V plus the volume of detached spheres."""
        return float(np.sum(np.where(self.detached, self.volume_m3, self.gamma_f() * self.volume_m3)))

    def abrasion_depth_m(self, x_edges_m, y_edges_m):
        """Abrasion depth on a plan-view grid: abraded volume of the spheres whose initial
        (x, y) falls in a cell, divided by the cell area.  Returns an (nx, ny) array."""
        x_edges_m = np.asarray(x_edges_m, dtype=float)
        y_edges_m = np.asarray(y_edges_m, dtype=float)
        for name, e in (("x_edges_m", x_edges_m), ("y_edges_m", y_edges_m)):
            if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
                raise ValueError(f"{name} must be a 1-D strictly increasing array of at least 2 edges")
        vol = np.where(self.detached, self.volume_m3, self.gamma_f() * self.volume_m3)
        hist, _, _ = np.histogram2d(self.xy0_m[:, 0], self.xy0_m[:, 1], bins=(x_edges_m, y_edges_m), weights=vol)
        return hist / np.outer(np.diff(x_edges_m), np.diff(y_edges_m))

    def summary(self):
        """Totals, for logs and case outputs."""
        return dict(sum_dE_J=float(np.sum(self.energy_j())), excluded_energy_J=float(np.sum(self.excluded_energy_j())),
                    abraded_volume_m3=self.abraded_volume_m3(), abraded_volume_energy_m3=self.abraded_volume_energy_m3(),
                    detached_volume_m3=self.detached_volume_m3(), n_detached=int(np.count_nonzero(self.detached)),
                    n_bonds_intact=int(np.count_nonzero(self.bond_intact)), unwatched_breaks=int(self.unwatched_breaks))

    # ---------- state ----------
    def state_dict(self):
        """Everything needed to continue bitwise identically, as numpy arrays."""
        fprev = np.array([[float(x) for vec in state for x in vec] for state in self._prev_states()]).reshape(-1, 12)
        return dict(
            params=np.array(json.dumps(dataclasses.asdict(self.params))),
            concrete_ids=self.concrete_ids, xy0_m=self.xy0_m, bond_pairs=self.bond_pairs,
            bond_intact=self.bond_intact, bond_energy0_j=self.bond_energy0_j, bond_energy_last_j=self.bond_energy_last_j,
            bond_watched=self.bond_watched, bond_limit_set_n=self._bond_limit_set_n,
            bond_fs2_last=self._bond_fs2_last, energy_contact_j=self.energy_contact_j, detached=self.detached,
            energy_eff_at_detach_j=self.energy_eff_at_detach_j, gamma_applied=self.gamma_applied,
            counters=np.array([self.unwatched_breaks, self._last_scan_iter, self._collider_actions], dtype=np.int64),
            contact_keys=np.array(self._contact_keys, dtype=np.int64).reshape(-1, 2), contact_prev=fprev,
        )

    def load_state_dict(self, state):
        """Restore what state_dict() gave (the scene must hold the same bodies and bonds)."""
        if not np.array_equal(state["concrete_ids"], self.concrete_ids):
            raise ValueError("load_state_dict: concrete_ids differ from this engine's")
        self.xy0_m = np.array(state["xy0_m"])
        self._bind_bonds(np.array(state["bond_pairs"], dtype=np.int64).reshape(-1, 2))
        for name in ("bond_intact", "bond_energy0_j", "bond_energy_last_j", "bond_watched", "energy_contact_j",
                     "detached", "energy_eff_at_detach_j", "gamma_applied"):
            setattr(self, name, np.array(state[name]))
        self._intact_pairs = set(map(tuple, self.bond_pairs[self.bond_intact].tolist()))
        self._energy_bond_cache = None
        self._find_bondless()
        self._bond_limit_set_n = np.array(state["bond_limit_set_n"])
        self._bond_fs2_last = np.array(state["bond_fs2_last"])
        self.unwatched_breaks, self._last_scan_iter, self._collider_actions = (int(v) for v in state["counters"])
        self._watch_list = np.flatnonzero(self.bond_watched)
        self._n_bodies_seen = -1
        self._contact_keys = []
        self._set_prev_states([])
        self._rebuild_contacts()
        saved = dict(zip(map(tuple, np.asarray(state["contact_keys"]).tolist()), np.asarray(state["contact_prev"]).tolist()))
        self._set_prev_states([_ZERO_STATE if k not in saved or not any(saved[k]) else
                               tuple(Vector3(*saved[k][i:i + 3]) for i in (0, 3, 6, 9)) for k in self._contact_keys])

    def sync_tags(self):
        """Write state_dict() into O.tags[label] (done before every O.save)."""
        buf = io.BytesIO()
        np.savez(buf, **self.state_dict())
        self._O.tags[self.params.label] = base64.b64encode(buf.getvalue()).decode("ascii")


def _find_collider(omega):
    from yade.wrapper import Collider
    return next((e for e in omega.engines if isinstance(e, Collider)), None)


def _runner(label):
    _ENGINES[label].step()


def _register(engine, omega):
    """Make the PyRunner's command resolvable and O.save refresh the tags."""
    sys.modules["__main__"].__dict__[_RUNNER_FUNCTION_NAME] = _runner
    _ENGINES[engine.params.label] = engine
    _wrap_save(type(omega))


def _wrap_save(omega_class):
    """O.tags is the only per-scene store O.save keeps that we may write; wrap the save
    methods once so that they write the engines' state there first."""
    for name in ("save", "saveTmp"):
        original = getattr(omega_class, name)
        if getattr(original, "_abrasion_wrapped", False):
            continue

        def wrapped(self, *args, _original=original, **kwargs):
            labels = {getattr(e, "label", "") for e in self.engines}
            for label, engine in _ENGINES.items():
                if label in labels:
                    engine.sync_tags()
            return _original(self, *args, **kwargs)

        wrapped._abrasion_wrapped = True
        setattr(omega_class, name, wrapped)


def install(concrete_ids, params=AbrasionParams(), omega=None, on_detach=None):
    """Create the engine for the concrete spheres `concrete_ids` of the current scene, put
    its labelled PyRunner just before NewtonIntegrator in O.engines, and return it.
    Call it once the invert's bonds exist; energies count from the next step.
    on_detach(body_ids): called with the ids of spheres the moment they become free
    fragments (e.g. to undo the invert's inertia factor and damping for them)."""
    from yade.wrapper import NewtonIntegrator, PyRunner
    if omega is None:
        from yade import O as omega
    if not isinstance(params, AbrasionParams):
        raise TypeError("params must be an AbrasionParams")
    engines = list(omega.engines)
    if any(getattr(e, "label", "") == params.label for e in engines):
        raise ValueError(f"an engine labelled {params.label!r} is already in O.engines")
    newton = [k for k, e in enumerate(engines) if isinstance(e, NewtonIntegrator)]
    if not newton:
        raise ValueError("O.engines has no NewtonIntegrator to place the abrasion engine before")
    engine = AbrasionEngine(concrete_ids, params, omega)
    engine.on_detach = on_detach
    engine._bind_bonds(engine._find_bonds())
    engine._initial_bond_state()
    engine._collider = _find_collider(omega)
    engine._contacts_dirty = True
    engine._rebuild_contacts()
    engine._scan_bonds()
    engine._apply_strength(np.arange(engine.concrete_ids.size), watch_weakened=False)
    runner = PyRunner(command=f"{_RUNNER_FUNCTION_NAME}({params.label!r})", iterPeriod=1, initRun=True, label=params.label)
    engines.insert(newton[0], runner)
    omega.engines = engines
    _register(engine, omega)
    return engine


def attach(label="abrasion", omega=None, on_detach=None):
    """Re-create the engine of an `O.load`-ed scene from O.tags[label] (on_detach as in install)."""
    if omega is None:
        from yade import O as omega
    if label not in omega.tags.keys():
        raise KeyError(f"O.tags has no abrasion state under {label!r} (was the scene saved with an engine installed?)")
    with np.load(io.BytesIO(base64.b64decode(omega.tags[label]))) as z:
        state = {k: z[k] for k in z.files}
    params = AbrasionParams(**json.loads(str(state["params"])))
    engine = AbrasionEngine(state["concrete_ids"], params, omega)
    engine.on_detach = on_detach
    engine._collider = _find_collider(omega)
    engine.load_state_dict(state)
    _register(engine, omega)
    return engine
