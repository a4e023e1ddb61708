"""Build the MuJoCo roller model of a CMD from a :class:`CMDParams` with ``mujoco.MjSpec``.

Tree (names in quotes are the MJCF names)::

    world
    ├── geom "floor" (plane, z = 0)
    └── body "pendulum"  (free joint "root"; frame origin = B on the axle, axes = pendulum frame P)
        │   mass m_p at (0, 0, h), principal inertia I_p = (pitch, roll, yaw) about the CoM
        │   sites "imu" (at the CoM), "base" (at B)
        └── body "wheel{i}" at (l_i, 0, 0)   hinge "wheel{i}" about x, damping k_vw, motor "motor{i}"
            └── body "roller{i}_{k}"  k = 0..N-1, hinge "roller{i}_{k}" about its own axis,
                                      damping k_vr, geom ellipsoid/sphere (the only floor contact)
            (wheel_contacts="centred": geom "tread{i}", a sphere of radius r_w on the wheel, is
             the wheel's only floor contact instead; the roller geoms collide with nothing)

Coordinates: the free joint carries the pendulum (position of B, orientation
``Rz(phi) Rx(theta_p)`` when the axle is level). The wheel hinge measures the wheel angle
*relative to the pendulum*, ``q_i = theta_i - theta_p`` (what a motor encoder on the body
reads); the analytic ``theta_i`` is relative to the non-pitching frame B. The motor acts on that
hinge, so ``tau_i`` acts on the wheel and ``-tau_i`` on the pendulum exactly as in eq (21), and
the hinge damping ``k_vw`` acts on ``theta_i_dot - theta_p_dot`` exactly as in the paper.
Roller hinge damping is ``k_vr`` about the roller axis (the paper's ``-k_vr Omega_i``). Rolling
friction ``-k_rw theta_i_dot`` acts on the *absolute* wheel rate with its reaction in the
ground; MuJoCo has no such passive element, so it is applied by :class:`MujocoCMD` each step as
a body torque on the wheel (``rolling_friction="torque"``, exact), or approximated by adding
``k_rw`` to the hinge damping (``rolling_friction="damping"``: differs by ``k_rw theta_p_dot``,
usable with ``mujoco.rollout``). Joint damping is the Rayleigh dissipation, i.e. the analytic
``CMDParams.friction="rayleigh"``; ``"eq23"``/``"author"`` raise :class:`ParameterError`
(``SUPPORTED_FRICTION``) rather than simulate a different robot than the analytic backend.

Masses: the analytic model has massless rollers inside ``m_w``, ``I_wx``, ``I_wyz``. Here a
fraction ``roller_mass_fraction`` of ``m_w`` is spread over the N rollers of a wheel and the hub
gets the rest, with its inertia reduced so that hub + rollers have exactly the wheel's
``(m_w, I_wx, I_wyz)`` about the wheel centre (checked in the tests).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from cmd_env.errors import ParameterError
from cmd_env.model.params import CMDParams
from cmd_env.mujoco.geometry import SHAPES, RollerGeometry, design_rollers

try:
    import mujoco
except ImportError as exc:  # pragma: no cover - mujoco is a hard dependency of this subpackage
    from cmd_env.errors import MissingDependencyError

    raise MissingDependencyError("mujoco", purpose="the MuJoCo roller model") from exc

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
JACOBIANS = {
    "auto": mujoco.mjtJacobian.mjJAC_AUTO,
    "dense": mujoco.mjtJacobian.mjJAC_DENSE,
    "sparse": mujoco.mjtJacobian.mjJAC_SPARSE,
}
ROLLING_FRICTION = ("torque", "damping")
ROLLER_SPIN = ("massless", "physical")
ROLLER_CONTACTS = ("previous", "current")
WHEEL_CONTACTS = ("deepest", "all", "centred")
ROLLERS = ("jointed", "jointless")

#: friction of a ``wheel_contacts="centred"`` contact along the roller's rolling direction
#: (MuJoCo's smallest, ``mujoco.mjMINMU``: the direction a free roller lets slide)
MU_FREE = float(mujoco.mjMINMU)

#: The benchmark's MuJoCo model: the keyword arguments of :class:`cmd_env.mujoco.sim.MujocoCMD`
#: (MujocoOptions fields and ``n_rollers``) that the envs' MuJoCo backends use on top of the
#: MujocoOptions defaults (``cmd_env.mujoco.batch.ENV_DEFAULT_OPTIONS``), and that
#: ``cmd-bench mujoco-study --preset benchmark`` measures. ``MujocoCMD(params)`` with no options is
#: the jointed reference model the earlier studies describe. Each choice and its evidence:
#: docs/mujoco.md "The benchmark model" -- one roller contact per wheel (no overlapping-barrel
#: scrub), contact-emulated massless rollers (2x cheaper), the pyramidal cone (no lift-off flicker
#: on rigid barrels), 24 rollers (the hand-over impact's turning drag ~ 1/N) and a stiffer
#: suspension (its roll under axial acceleration cambers the wheels: the unloaded end wheel hops
#: at the hand-overs and loses its axial roller drag, which the lean couples into yaw).
BENCHMARK_MODEL = {"rollers": "jointless", "wheel_contacts": "deepest", "cone": "pyramidal",
                   "suspension_stiffness": 50000.0, "n_rollers": 24}

#: CMDParams.friction models the MuJoCo model reproduces (joint damping = Rayleigh dissipation)
SUPPORTED_FRICTION = ("rayleigh",)


class TippingWarning(UserWarning):
    """The design cannot stand on its wheels about the roll axis (see ``build``)."""


def com_axle_offset(params: CMDParams) -> float:
    """Position along the axle (b_x) of the whole robot's centre of mass [m].

    The pendulum's CoM is on the axle's origin B (x = 0); each wheel adds ``m_w`` at ``l_i``.
    """
    return float(params.m_w * np.sum(params.l_arr) / (params.m_p + params.n_w * params.m_w))


def _warn_if_com_outside_wheels(params: CMDParams) -> None:
    """Warn when the CoM does not project strictly between the outermost wheels.

    The analytic model has no roll degree of freedom; in MuJoCo such a robot falls over
    sideways (about b_y) whatever the wheel torques (``MujocoCMD.tipped()`` reports it).
    """
    x = com_axle_offset(params)
    lo, hi = float(np.min(params.l_arr)), float(np.max(params.l_arr))
    if not lo < x < hi:
        warnings.warn(
            f"the centre of mass projects to x = {x:.4g} m on the axle, outside the wheels "
            f"[min l, max l] = [{lo:.4g}, {hi:.4g}] m: in MuJoCo this robot tips over about the "
            "roll axis (the analytic model has no roll); check MujocoCMD.tipped()",
            TippingWarning, stacklevel=3,
        )


# collision bits: rollers (and the chassis) collide with the floor only, never with each other
_BIT_ROBOT, _BIT_FLOOR = 2, 1


@dataclass(frozen=True)
class MujocoOptions:
    """Simulation and contact settings of the roller model (defaults chosen in docs/mujoco.md).

    Attributes:
        timestep: physics step [s].
        integrator: ``"euler"`` (default: MuJoCo's Euler integrates joint damping implicitly,
            which the rollers with ``k_vr`` need -- axial inertia 2.9e-8 kg m^2 at 12 rollers,
            4.4e-8 at 8, 1.7e-8 at 20; identical results to ``"implicitfast"`` here and 1-2 %
            faster, measured in docs/mujoco.md), ``"implicitfast"``, ``"implicit"`` or
            ``"rk4"`` (unstable with these rollers: no implicit damping).
        cone: friction cone, ``"elliptic"`` or ``"pyramidal"``.
        impratio: ratio of frictional to normal constraint impedance (higher: less creep).
        solref_timeconst: contact time constant [s]; MuJoCo needs ``>= 2 * timestep``
            (``None``: ``2 * timestep``, the stiffest that MuJoCo allows).
        solref_dampratio: contact damping ratio.
        solimp: contact impedance ``(d0, dwidth, width, midpoint, power)``,
            ``0 < d0 <= dwidth < 1``, ``width > 0``, ``0 < midpoint < 1``, ``power >= 1``.
        friction: roller--floor sliding friction coefficient.
        condim: contact dimensionality, an integer 1, 3, 4 or 6 (3: sliding friction only).
        noslip_iterations: MuJoCo's post-hoc no-slip solver iterations, an integer (0 = off).
        solver_iterations: main constraint-solver iterations, an integer >= 1.
        jacobian: ``"sparse"`` (default: rollers are leaves of the tree, ~10 % faster than
            dense at 12 rollers), ``"dense"`` or ``"auto"``.
        contact_pairs: declare every roller--floor (and chassis--floor) contact as an explicit
            ``<pair>`` and switch the broad phase off for them (faster: no all-geom sweep);
            ``False`` uses contype/conaffinity bits instead (same physics). A ``bool``.
        roller_shape: ``"ellipsoid"`` (barrels) or ``"sphere"`` (tangent spheres).
        roller_semi_axis: barrel semi-axis ``A`` along the roller axis [m] (``None``: the value
            that makes the wheel roundest; see :func:`~cmd_env.mujoco.geometry.design_rollers`).
        roller_mass_fraction: share of ``m_w`` carried by the rollers of a wheel, in (0, 1).
        rolling_friction: how ``k_rw`` is modelled: ``"torque"`` (exact, applied each step by
            :class:`MujocoCMD`) or ``"damping"`` (added to the wheel hinge damping).
        accelerometer_sensor: compile MuJoCo's accelerometer sensor (default; evaluated every
            step, which needs ``mj_rnePostConstraint``, ~8 % of a step). ``False``:
            ``CMDSensors.imu_accel()`` computes it on demand, once per query, from the current
            velocities and the last step's accelerations (the sensor uses the velocities at the
            start of the last step; the two differ by O(dt), ~1e-4 relative).
        visual: add visual geoms (hubs, CoM marker; the body box also collides with the
            floor, so a robot that tips over rests on it) and the tracking camera. A ``bool``.
        suspension_stiffness: spring rate [N/m] of a vertical slide joint (in the pendulum
            frame) between the body and each wheel, preloaded so that every wheel sits at its
            nominal place at rest (:func:`suspension_preload`); ``None``: rigid axle. Default
            8000 N/m (the prototype has suspension, paper footnote 2; a rigid axle on four
            wheels chatters at speed, docs/mujoco.md "The axle-motion failure").
        suspension_damping_ratio: damping of the suspension relative to critical for the
            wheel mass, ``c = 2 zeta sqrt(k m_w)``.
        roller_spin: ``"massless"`` (default): :class:`MujocoCMD` emulates the analytic
            model's massless rollers -- before every physics step, a roller out of contact has
            no hinge damping and spins at eq (7)'s rate, so it meets the floor without a
            spin-up impulse; the rollers in contact carry the ``k_vr`` hinge damping.
            ``"physical"``: ``k_vr`` damping on every roller hinge at all times (rollers out of
            contact stop within ~0.3 ms and must be spun up by friction at each transition).
        roller_contacts: which contacts the per-step work of ``roller_spin="massless"`` (and the
            rolling-friction torque) reads before each ``mj_step``: ``"current"`` (default):
            the position stage (kinematics, collision) is computed at the current ``qpos``
            first, the per-step work reads its contacts, and the step goes on from the
            velocity stage (``mj_fwdPosition``, ``pre_step``, ``mj_forwardSkip(mjSTAGE_POS)``,
            ``mj_Euler`` -- without the per-step work, bit-identical to ``mj_step``; tested);
            ``"previous"`` (the model before this fix): those of the previous ``mj_step``'s
            position stage -- one physics step stale, so a roller that has just touched the
            floor is still spun freely and undamped for one step, which tipped Figs 5-7 over
            (docs/mujoco.md "Stale contacts").
        compiled_period: run the physics steps of a control period (``roller_contacts=
            "current"``) in one compiled call (:func:`cmd_env.mujoco._fast.advance_current`:
            numba calling MuJoCo's C API, no Python per physics step, GIL released for the
            whole period) -- default, when available (:func:`cmd_env.mujoco._fast.c_api`);
            ``False``: the Python loop over the same MuJoCo functions. Bit-identical
            trajectories either way (tested); a ``bool``. Not part of the options' repr or
            equality (it changes how, not what, is simulated).
        pair_filter: in the compiled ``rollers="jointless"`` period, test only the roller--floor
            pairs whose roller can reach the floor (:mod:`cmd_env.mujoco.pair_filter`: tight
            per-step bounding radii for MuJoCo's own pair early-out, checked after every
            position stage, the stage redone unfiltered if a skipped roller could touch) --
            default; the same contacts, bit-identical trajectories (tested). ``False``: MuJoCo
            tests every pair. A ``bool``; like ``compiled_period`` not part of repr/equality.
        wheel_contacts: which roller--floor contacts of a wheel carry load. ``"all"``
            (default): every contact -- the overlapping barrels of two neighbouring rollers
            touch together around each hand-over, ~12 mm apart along the axle; turning makes
            their floor velocities differ by ``phi_dot * 12 mm``, mostly along the roller
            axis, so one of them scrubs at ``mu N``: turning drag 1.8-2.9x the analytic model's
            at mu = 3 (docs/mujoco.md "Turning drag"). ``"deepest"``: one contact per wheel,
            the deepest (smallest distance), as on a real Mecanum wheel whose rollers are
            truncated at the hand-over; :class:`MujocoCMD` drops the others after the collision
            stage of every physics step and rebuilds the constraints. It removes the scrub
            (turning drag within 7 % of the analytic one) and improves every closed-loop
            scenario but one: Fig 5 then tips over at 6.5 s (its yaw rate runs away past the
            reference: the unloaded end wheel hops at the hand-overs of its cambered roll and
            loses its axial roller drag, which the lean couples into yaw; a stiffer
            ``suspension_stiffness`` stops it on the jointless candidate -- docs/mujoco.md
            "Fig 5 on one contact per wheel"), so it is not the default yet.
            ``"centred"``: the idealised Mecanum wheel of the analytic model -- one contact per
            wheel, always under the wheel centre: a sphere of radius ``r_w`` on the wheel body
            ("tread{i}") is the only wheel geom touching the floor; :class:`MujocoCMD` turns
            its contact frame after every collision stage so that the first tangent is the
            roller axis ``Rz(alpha_i) b_x`` (projected on the floor) with friction ``mu`` and
            the second (the roller's rolling direction) has MuJoCo's minimum friction
            (:data:`MU_FREE`), and applies the roller drag ``-k_vr Omega / r_r`` (``Omega =
            v_s / r_r``, ``v_s`` the contact point's velocity along the rolling direction) as
            a force on the wheel at the contact. The rollers keep their bodies, mass and
            inertia (spun at eq (7)'s rate, no contact). No roller ripple, no moving contact,
            no hand-over: what the analytic model assumes; finite friction, compliance, slip,
            roll and lift-off remain (docs/mujoco.md "Turning drag").
        rollers: ``"jointed"`` (default): every roller a body on its own hinge (48 roller dofs
            at 4 x 12). ``"jointless"`` (exploratory, opt-in; docs/mujoco.md "Jointless
            rollers"): no roller bodies or hinges -- the same roller geoms are fixed to the
            wheel body (which carries the whole ``m_w``, ``I_wx``, ``I_wyz``), and a free,
            massless roller is emulated by the contact: after every collision stage
            :class:`MujocoCMD` turns each roller contact's frame so that its first tangent is
            the roller axis projected on the contact plane (friction ``mu``) and its second the
            roller's rolling direction (friction :data:`MU_FREE`), rebuilds the constraints
            and applies the roller drag ``-k_vr v_s / b^2`` along the rolling direction at the
            contact (``v_s`` the wheel's slip velocity there). nv 14 instead of 62, the physics
            2.2-2.6x cheaper. With the default elliptic cone a wheel loses the floor for single
            steps in straight driving (~2 % of the wheel-steps); ``cone="pyramidal"`` with
            ``wheel_contacts="deepest"`` does not (measured in the docs). Not with
            ``wheel_contacts="centred"``. Shown in the repr only when not the default.
        roller_truncation: ``None`` (default): every roller is the whole ellipsoid barrel, so
            a roller can carry the wheel past its hand-over (the barrels overlap). A number
            ``m >= 0`` (opt-in, with ``wheel_contacts="deepest"`` and ellipsoid rollers): the
            rollers are truncated like a real Mecanum wheel's -- a roller contact whose point
            lies further than ``(1 + m) s_h`` from the roller centre along the roller axis is
            dropped after the collision stage (before the choice of the deepest), ``s_h`` the
            axial position of the contact at the level-floor hand-over
            (:meth:`~cmd_env.mujoco.geometry.RollerGeometry.handover_axial`, 9.39 mm for the
            paper's wheel at 12 rollers). Without it a tilt of the axle (roll) shifts every
            hand-over towards the lower end of the barrels and so the mean contact along the
            axle, by ~0.28 mm per mrad of roll; truncated, a cambered wheel drops by the full
            ``roll x 12 mm`` at every hand-over, so Fig 5 falls sooner: not a Fig 5 fix
            (docs/mujoco.md "Fig 5 on one contact per wheel"). Shown in the repr only when set.

    Every field is validated: a wrong value or type raises :class:`ParameterError` naming it.
    """

    timestep: float = 0.001
    integrator: str = "euler"
    cone: str = "elliptic"
    impratio: float = 10.0
    solref_timeconst: float | None = None
    solref_dampratio: float = 1.0
    solimp: tuple[float, ...] = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float = 3.0
    condim: int = 3
    noslip_iterations: int = 0
    solver_iterations: int = 50
    jacobian: str = "sparse"
    contact_pairs: bool = True
    roller_shape: str = "ellipsoid"
    roller_semi_axis: float | None = None
    roller_mass_fraction: float = 0.2
    rolling_friction: str = "torque"
    accelerometer_sensor: bool = True
    visual: bool = True
    suspension_stiffness: float | None = 8000.0
    suspension_damping_ratio: float = 0.7
    roller_spin: str = "massless"
    roller_contacts: str = "current"
    # (how, not what, is simulated: left out of repr, equality and hash, so reports headed by the
    # options' repr and the per-model caches keyed by them do not change with it)
    compiled_period: bool = field(default=True, repr=False, compare=False)
    pair_filter: bool = field(default=True, repr=False, compare=False)
    wheel_contacts: str = "all"
    # (repr only when not the default: reports headed by the options' repr stay as they were)
    rollers: str = field(default="jointed", repr=False)
    roller_truncation: float | None = field(default=None, repr=False)

    def __post_init__(self):
        def chk(name, ok, allowed):
            if not ok:
                raise ParameterError(name, getattr(self, name), allowed)

        chk("timestep", _finite(self.timestep) and 0 < self.timestep <= 0.02, "0 < timestep <= 0.02 s")
        chk("integrator", _choice(self.integrator, INTEGRATORS), f"one of {sorted(INTEGRATORS)}")
        chk("cone", _choice(self.cone, CONES), f"one of {sorted(CONES)}")
        chk("impratio", _finite(self.impratio) and self.impratio >= 1, ">= 1")
        if self.solref_timeconst is not None:
            chk(
                "solref_timeconst",
                _finite(self.solref_timeconst) and self.solref_timeconst >= 2 * self.timestep,
                f">= 2 * timestep = {2 * self.timestep:g} s (MuJoCo's stability limit), or None",
            )
        chk("solref_dampratio", _finite(self.solref_dampratio) and self.solref_dampratio > 0, "> 0")
        solimp_allowed = ("5 numbers (d0, dwidth, width, midpoint, power) with "
                          "0 < d0 <= dwidth < 1, width > 0, 0 < midpoint < 1, power >= 1")
        try:
            si = tuple(float(x) for x in self.solimp)
        except (TypeError, ValueError):
            si = None
        chk("solimp", si is not None and len(si) == 5 and all(map(math.isfinite, si))
            and 0 < si[0] <= si[1] < 1 and si[2] > 0 and 0 < si[3] < 1 and si[4] >= 1,
            solimp_allowed)
        object.__setattr__(self, "solimp", si)
        chk("friction", _finite(self.friction) and self.friction > 0, "> 0")
        chk("condim", _int(self.condim) and self.condim in (1, 3, 4, 6), "an integer, one of 1, 3, 4, 6")
        chk("noslip_iterations", _int(self.noslip_iterations) and self.noslip_iterations >= 0,
            "an integer >= 0")
        chk("solver_iterations", _int(self.solver_iterations) and self.solver_iterations >= 1,
            "an integer >= 1")
        chk("jacobian", _choice(self.jacobian, JACOBIANS), f"one of {sorted(JACOBIANS)}")
        chk("contact_pairs", _bool(self.contact_pairs), "True or False")
        chk("roller_shape", _choice(self.roller_shape, SHAPES), f"one of {SHAPES}")
        if self.roller_semi_axis is not None:
            chk("roller_semi_axis", _finite(self.roller_semi_axis) and self.roller_semi_axis > 0,
                "None or a finite length > 0 m (the geometry then checks r_r <= A <= 3 A_curv)")
        chk(
            "roller_mass_fraction",
            _finite(self.roller_mass_fraction) and 0 < self.roller_mass_fraction < 1,
            "0 < fraction < 1",
        )
        chk("rolling_friction", _choice(self.rolling_friction, ROLLING_FRICTION),
            f"one of {ROLLING_FRICTION}")
        chk("accelerometer_sensor", _bool(self.accelerometer_sensor), "True or False")
        chk("visual", _bool(self.visual), "True or False")
        if self.suspension_stiffness is not None:
            chk("suspension_stiffness", _finite(self.suspension_stiffness) and self.suspension_stiffness > 0,
                "None (rigid axle) or a spring rate > 0 N/m")
        chk("roller_spin", _choice(self.roller_spin, ROLLER_SPIN), f"one of {ROLLER_SPIN}")
        chk("roller_contacts", _choice(self.roller_contacts, ROLLER_CONTACTS), f"one of {ROLLER_CONTACTS}")
        chk("compiled_period", _bool(self.compiled_period), "True or False")
        chk("pair_filter", _bool(self.pair_filter), "True or False")
        chk("wheel_contacts", _choice(self.wheel_contacts, WHEEL_CONTACTS), f"one of {WHEEL_CONTACTS}")
        chk("rollers", _choice(self.rollers, ROLLERS), f"one of {ROLLERS}")
        chk("rollers", not (self.rollers == "jointless" and self.wheel_contacts == "centred"),
            "'jointed' with wheel_contacts='centred' (the centred tread has no roller contacts)")
        if self.roller_truncation is not None:
            chk("roller_truncation", _finite(self.roller_truncation) and 0 <= self.roller_truncation <= 1,
                "None or a margin 0 <= m <= 1 (the kept length of a roller over its hand-over length)")
            chk("roller_truncation", self.wheel_contacts == "deepest",
                "None unless wheel_contacts='deepest' (a truncated roller is chosen among the "
                "deepest contacts of its wheel)")
            chk("roller_truncation", self.roller_shape == "ellipsoid",
                "None unless roller_shape='ellipsoid' (spheres have no axis to truncate)")
            object.__setattr__(self, "roller_truncation", float(self.roller_truncation))
        chk("suspension_damping_ratio", _finite(self.suspension_damping_ratio) and self.suspension_damping_ratio >= 0,
            ">= 0")
        # store plain Python types (numpy scalars are accepted on input)
        for name in ("condim", "noslip_iterations", "solver_iterations"):
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("contact_pairs", "accelerometer_sensor", "visual", "compiled_period", "pair_filter"):
            object.__setattr__(self, name, bool(getattr(self, name)))

    @property
    def timeconst(self) -> float:
        return 2.0 * self.timestep if self.solref_timeconst is None else self.solref_timeconst

    @classmethod
    def from_kwargs(cls, timestep: float | None = None, **options) -> "MujocoOptions":
        names = {f.name for f in fields(cls)}
        bad = sorted(set(options) - names)
        if bad:
            raise ParameterError(bad[0], options[bad[0]], f"one of the MujocoOptions fields {sorted(names)}")
        if timestep is not None:
            options["timestep"] = timestep
        return cls(**options)

    def as_dict(self) -> dict:
        return asdict(self)


#: rollers per wheel of ``MujocoCMD`` / :func:`build` when not given (the reference model's)
DEFAULT_N_ROLLERS = 12


def reference_model() -> dict:
    """The jointed reference model as the envs' ``mujoco`` option: every key of
    :data:`BENCHMARK_MODEL` at ``MujocoCMD``'s default (``MujocoOptions()``'s fields,
    :data:`DEFAULT_N_ROLLERS`), so ``mujoco=reference_model()`` undoes the benchmark model."""
    d = MujocoOptions()
    return {k: (DEFAULT_N_ROLLERS if k == "n_rollers" else getattr(d, k)) for k in BENCHMARK_MODEL}


_generated_repr = MujocoOptions.__repr__


def _options_repr(self) -> str:
    s = _generated_repr(self)
    if self.rollers != "jointed":
        s = f"{s[:-1]}, rollers={self.rollers!r})"
    if self.roller_truncation is not None:
        s = f"{s[:-1]}, roller_truncation={self.roller_truncation!r})"
    return s


MujocoOptions.__repr__ = _options_repr


def _finite(x) -> bool:
    if isinstance(x, (bool, np.bool_, str)):
        return False
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _int(x) -> bool:
    """An integer (Python or numpy), not a bool and not a float such as 3.0 or 1.7."""
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _bool(x) -> bool:
    return isinstance(x, (bool, np.bool_))


def _choice(x, choices) -> bool:
    return isinstance(x, str) and x in choices


@dataclass
class ModelIndex:
    """Addresses into qpos/qvel/ctrl/sensordata, so no code indexes them by magic numbers."""

    n_w: int
    n_rollers: int
    root_qpos: int  # 7 entries: x y z qw qx qy qz
    root_dof: int  # 6 entries: world linear velocity, local angular velocity
    pendulum_body: int
    wheel_bodies: np.ndarray  # (n_w,)
    wheel_qpos: np.ndarray  # (n_w,)
    wheel_dof: np.ndarray  # (n_w,)
    roller_qpos: np.ndarray  # (n_w, N)
    roller_dof: np.ndarray  # (n_w, N)
    roller_geoms: np.ndarray  # (n_w, N)
    roller_psi: np.ndarray  # (N,) wheel angle of roller k at rest
    actuators: np.ndarray  # (n_w,)
    floor_geom: int
    imu_site: int
    sensor: dict = field(default_factory=dict)  # name -> (adr, dim)
    susp_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (n_w,) or (0,)
    susp_dof: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    tread_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # (n_w,) "centred"


@dataclass
class BuiltModel:
    """The compiled model, its spec, the index, and what the builder chose."""

    spec: "mujoco.MjSpec"
    model: "mujoco.MjModel"
    index: ModelIndex
    params: CMDParams
    options: MujocoOptions
    geometry: RollerGeometry
    roller_mass: float
    hub_inertia: tuple[float, float, float]

    def to_xml(self) -> str:
        return self.spec.to_xml()


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _mat2quat(mat: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=float).ravel())
    return q


def build(params: CMDParams, n_rollers: int = DEFAULT_N_ROLLERS, options: MujocoOptions | None = None) -> BuiltModel:
    """Build and compile the roller model.

    Raises :class:`ParameterError` on bad input, including ``params.friction`` other than
    ``"rayleigh"``. Warns (:class:`TippingWarning`) when the robot's centre of mass does not
    project strictly between the outermost wheels (it then tips over about the roll axis).
    """
    if not isinstance(params, CMDParams):
        raise ParameterError("params", type(params).__name__, "a cmd_env.model.CMDParams")
    if isinstance(n_rollers, bool) or not isinstance(n_rollers, (int, np.integer)) or n_rollers < 3:
        raise ParameterError("n_rollers", n_rollers, "an integer >= 3 rollers per wheel")
    n_rollers = int(n_rollers)
    if options is not None and not isinstance(options, MujocoOptions):
        raise ParameterError("options", type(options).__name__, "a MujocoOptions or None")
    opt = options or MujocoOptions()
    p = params
    if p.friction not in SUPPORTED_FRICTION:
        raise ParameterError(
            "friction", p.friction, f"one of {SUPPORTED_FRICTION} for the MuJoCo model",
            "CMDParams.friction selects the analytic friction model; the MuJoCo model has joint "
            "damping k_vw, k_vr (and the k_rw ground torque), i.e. the Rayleigh dissipation, and "
            "cannot reproduce 'eq23'/'author'. Use params.replace(friction='rayleigh') -- and the "
            "same params in the analytic model -- so both backends simulate the same robot",
        )
    _warn_if_com_outside_wheels(p)
    a_design = float(np.median(np.abs(p.alpha_arr)))
    # every wheel gets its own design angle (the envelope depends on sin^2 alpha_i)
    geoms = [design_rollers(p.r_w, p.r_r, n_rollers, a, opt.roller_shape, opt.roller_semi_axis)
             for a in p.alpha]
    geo0 = design_rollers(p.r_w, p.r_r, n_rollers, a_design, opt.roller_shape, opt.roller_semi_axis)

    jointless = opt.rollers == "jointless"
    # (jointless: the rollers are geoms of the wheel body, which carries the whole wheel)
    m_roll = 0.0 if jointless else opt.roller_mass_fraction * p.m_w / n_rollers
    m_hub = p.m_w - n_rollers * m_roll
    psi = 2.0 * math.pi * np.arange(n_rollers) / n_rollers

    spec = mujoco.MjSpec()
    spec.modelname = f"cmd_{p.name}_{p.n_w}w_{n_rollers}r"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.degree = False
    o = spec.option
    o.timestep = opt.timestep
    o.integrator = INTEGRATORS[opt.integrator]
    o.cone = CONES[opt.cone]
    o.impratio = opt.impratio
    o.noslip_iterations = int(opt.noslip_iterations)
    o.iterations = int(opt.solver_iterations)
    o.jacobian = JACOBIANS[opt.jacobian]
    o.gravity = [0.0, 0.0, -p.g]

    solref = [opt.timeconst, opt.solref_dampratio]
    wb = spec.worldbody
    bits = (lambda a, b: (0, 0)) if opt.contact_pairs else (lambda a, b: (a, b))
    floor = wb.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
        contype=bits(_BIT_FLOOR, _BIT_ROBOT)[0], conaffinity=bits(_BIT_FLOOR, _BIT_ROBOT)[1],
        condim=opt.condim,
        friction=[opt.friction, 0.005, 0.0001], solref=solref, solimp=list(opt.solimp),
    )
    if opt.visual:
        _add_visual_assets(spec, floor)
        wb.add_light(name="sun", pos=[0, 0, 3], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)

    body = wb.add_body(name="pendulum", pos=[0, 0, p.r_w])
    body.add_freejoint(name="root")
    body.explicitinertial = True
    body.mass = p.m_p
    body.ipos = [0.0, 0.0, p.h]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = list(p.I_p)
    body.add_site(name="base", pos=[0, 0, 0], size=[0.005, 0, 0])
    body.add_site(name="imu", pos=[0, 0, p.h], size=[0.005, 0, 0])
    if opt.visual:
        half_w = max(abs(x) for x in p.l) + 0.01
        zlen = max(p.h * 2.0, 2.5 * p.r_w)
        body.add_geom(
            name="chassis", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half_w, 0.6 * p.r_w, zlen / 2], pos=[0, 0, zlen / 2 + 0.2 * p.r_w],
            contype=bits(_BIT_ROBOT, _BIT_FLOOR)[0], conaffinity=bits(_BIT_ROBOT, _BIT_FLOOR)[1],
            group=1, rgba=[0.25, 0.45, 0.8, 1.0],
        )
        body.add_geom(
            name="com_marker", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.6 * p.r_r, 0, 0],
            pos=[0, -0.6 * p.r_w - 0.002, p.h], contype=0, conaffinity=0, group=1,
            rgba=[1, 0.8, 0, 1],
        )
        body.add_camera(name="side", pos=[0, -0.75, 0.3], xyaxes=[1, 0, 0, 0, 0.35, 1],
                        mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)

    centred = opt.wheel_contacts == "centred"
    # rollers collide with the floor unless the wheel is the idealised one ("centred": tread)
    rbits = (lambda a, b: (0, 0)) if centred else bits
    damping_w = p.k_vw + (p.k_rw if opt.rolling_friction == "damping" else 0.0)
    preload = suspension_preload(p)
    hub_inertia = None
    for i in range(p.n_w):
        g = geoms[i]
        alpha = p.alpha[i]
        i_ax, i_perp = g.roller_mass_inertia(m_roll)
        # inertia of the N rollers about the wheel centre, in the wheel frame (diagonal by symmetry)
        J = np.zeros((3, 3))
        for k in range(n_rollers):
            Rk = _rx(psi[k]) @ _roller_frame(alpha)
            c = _rx(psi[k]) @ np.array([0.0, 0.0, -g.R_c])
            J += Rk @ np.diag([i_ax, i_perp, i_perp]) @ Rk.T + m_roll * (c @ c * np.eye(3) - np.outer(c, c))
        hub = (p.I_wx - J[0, 0], p.I_wyz - J[1, 1], p.I_wyz - J[2, 2])
        if min(hub) <= 0:
            raise ParameterError(
                "roller_mass_fraction", opt.roller_mass_fraction,
                "small enough that the hub keeps a positive inertia",
                f"rollers alone give ({J[0, 0]:.3g}, {J[1, 1]:.3g}) > (I_wx, I_wyz)",
            )
        hub_inertia = hub
        wheel = body.add_body(name=f"wheel{i}", pos=[p.l[i], 0.0, 0.0])
        wheel.explicitinertial = True
        wheel.mass = m_hub
        wheel.ipos = [0.0, 0.0, 0.0]
        wheel.iquat = [1.0, 0.0, 0.0, 0.0]
        wheel.inertia = list(hub)
        if opt.suspension_stiffness is not None:
            k_s = float(opt.suspension_stiffness)
            wheel.add_joint(name=f"susp{i}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                            stiffness=k_s, springref=-float(preload[i]) / k_s,
                            damping=2.0 * opt.suspension_damping_ratio * math.sqrt(k_s * p.m_w))
        wheel.add_joint(name=f"wheel{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0], damping=damping_w)
        if opt.visual:
            wheel.add_geom(
                name=f"hub{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[0.55 * p.r_w, 0.35 * g.A * abs(math.cos(alpha)) + 1e-3, 0],
                quat=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0],
                contype=0, conaffinity=0, group=1, rgba=[0.3, 0.3, 0.3, 1],
            )
        if centred:
            # the only floor contact of the wheel: a sphere of radius r_w (contact always under
            # the wheel centre); no mass of its own (explicit inertials)
            wheel.add_geom(
                name=f"tread{i}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[p.r_w, 0, 0],
                contype=bits(_BIT_ROBOT, _BIT_FLOOR)[0], conaffinity=bits(_BIT_ROBOT, _BIT_FLOOR)[1],
                condim=opt.condim, friction=[opt.friction, 0.005, 0.0001], solref=solref,
                solimp=list(opt.solimp), group=3, rgba=[0.5, 0.5, 0.5, 0.0],
            )
        for k in range(n_rollers):
            Rk = _rx(psi[k]) @ _roller_frame(alpha)
            c = _rx(psi[k]) @ np.array([0.0, 0.0, -g.R_c])
            shade = 0.85 if k % 2 == 0 else 0.6
            if jointless:
                # the roller geom fixed to the wheel (its frame: x = the roller axis)
                wheel.add_geom(
                    name=f"roller{i}_{k}", pos=list(c), quat=list(_mat2quat(Rk)),
                    type=(mujoco.mjtGeom.mjGEOM_ELLIPSOID if g.shape == "ellipsoid"
                          else mujoco.mjtGeom.mjGEOM_SPHERE),
                    size=[g.A, g.b, g.b] if g.shape == "ellipsoid" else [g.b, 0, 0],
                    contype=rbits(_BIT_ROBOT, _BIT_FLOOR)[0],
                    conaffinity=rbits(_BIT_ROBOT, _BIT_FLOOR)[1], condim=opt.condim,
                    friction=[opt.friction, 0.005, 0.0001], solref=solref, solimp=list(opt.solimp),
                    rgba=[shade, 0.2, 0.2, 1],
                )
                continue
            rb = wheel.add_body(name=f"roller{i}_{k}", pos=list(c), quat=list(_mat2quat(Rk)))
            rb.explicitinertial = True
            rb.mass = m_roll
            rb.ipos = [0.0, 0.0, 0.0]
            rb.iquat = [1.0, 0.0, 0.0, 0.0]
            rb.inertia = [i_ax, i_perp, i_perp]
            rb.add_joint(name=f"roller{i}_{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0], damping=p.k_vr)
            if g.shape == "ellipsoid":
                rb.add_geom(
                    name=f"roller{i}_{k}", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[g.A, g.b, g.b],
                    contype=rbits(_BIT_ROBOT, _BIT_FLOOR)[0],
                    conaffinity=rbits(_BIT_ROBOT, _BIT_FLOOR)[1], condim=opt.condim,
                    friction=[opt.friction, 0.005, 0.0001], solref=solref, solimp=list(opt.solimp),
                    rgba=[shade, 0.2, 0.2, 1],
                )
            else:
                rb.add_geom(
                    name=f"roller{i}_{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[g.b, 0, 0],
                    contype=rbits(_BIT_ROBOT, _BIT_FLOOR)[0],
                    conaffinity=rbits(_BIT_ROBOT, _BIT_FLOOR)[1], condim=opt.condim,
                    friction=[opt.friction, 0.005, 0.0001], solref=solref, solimp=list(opt.solimp),
                    rgba=[shade, 0.2, 0.2, 1],
                )
        spec.add_actuator(
            name=f"motor{i}", target=f"wheel{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gainprm=[1.0] + [0.0] * 9, ctrllimited=True, ctrlrange=[-p.tau_max, p.tau_max],
        )

    if opt.contact_pairs:
        friction5 = [opt.friction, opt.friction, 0.005, 0.0001, 0.0001]
        names = ([f"tread{i}" for i in range(p.n_w)] if centred else
                 [f"roller{i}_{k}" for i in range(p.n_w) for k in range(n_rollers)])
        if opt.visual:
            names.append("chassis")
        for gname in names:
            spec.add_pair(geomname1="floor", geomname2=gname, condim=opt.condim,
                          friction=friction5, solref=solref, solimp=list(opt.solimp))

    # sensors: IMU (gyro, accelerometer, orientation), encoders, ground truth
    def sens(name, typ, objtype, objname):
        spec.add_sensor(name=name, type=typ, objtype=objtype, objname=objname)

    S, O = mujoco.mjtSensor, mujoco.mjtObj
    sens("imu_gyro", S.mjSENS_GYRO, O.mjOBJ_SITE, "imu")
    if opt.accelerometer_sensor:
        sens("imu_accel", S.mjSENS_ACCELEROMETER, O.mjOBJ_SITE, "imu")
    sens("imu_quat", S.mjSENS_FRAMEQUAT, O.mjOBJ_SITE, "imu")
    for i in range(p.n_w):
        sens(f"enc_pos{i}", S.mjSENS_JOINTPOS, O.mjOBJ_JOINT, f"wheel{i}")
        sens(f"enc_vel{i}", S.mjSENS_JOINTVEL, O.mjOBJ_JOINT, f"wheel{i}")
    sens("base_pos", S.mjSENS_FRAMEPOS, O.mjOBJ_SITE, "base")
    sens("base_quat", S.mjSENS_FRAMEQUAT, O.mjOBJ_SITE, "base")
    sens("base_linvel", S.mjSENS_FRAMELINVEL, O.mjOBJ_SITE, "base")
    sens("base_angvel", S.mjSENS_FRAMEANGVEL, O.mjOBJ_SITE, "base")

    model = spec.compile()
    index = _make_index(model, p.n_w, n_rollers, psi)
    return BuiltModel(spec, model, index, p, opt, geo0 if len(set(abs(a) for a in p.alpha)) == 1 else geoms[0],
                      m_roll, tuple(hub_inertia))


def suspension_preload(params: CMDParams) -> np.ndarray:
    """Static spring force of each wheel's suspension at rest [N] (n_w,).

    The pendulum's weight ``m_p g`` (the wheels stand on the floor themselves) shared by equal
    springs on a line: ``N_i = a + b (l_i - mean l)`` with ``sum N_i = m_p g`` and
    ``sum N_i l_i = 0`` (the pendulum's CoM is above B, x = 0). Each spring is preloaded with
    its ``N_i`` so that at rest every wheel sits at its nominal place (deflection 0).
    """
    l = params.l_arr
    W = params.m_p * params.g
    dl = l - l.mean()
    return W / params.n_w + W * (0.0 - l.mean()) / np.sum(dl**2) * dl


def roller_geometries(built: BuiltModel) -> list[RollerGeometry]:
    """The roller geometry of each wheel (they differ only if the |alpha_i| differ)."""
    p, opt = built.params, built.options
    return [design_rollers(p.r_w, p.r_r, built.index.n_rollers, a, opt.roller_shape,
                           opt.roller_semi_axis) for a in p.alpha]


def _roller_frame(alpha: float) -> np.ndarray:
    """Columns: roller axis Rz(alpha) b_x, its in-plane normal, b_z (roller at the bottom)."""
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _add_visual_assets(spec, floor) -> None:
    spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.82, 0.82, 0.82], rgb2=[0.62, 0.62, 0.62], width=256, height=256,
    )
    mat = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.05)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    floor.material = "grid"
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720


def _make_index(model, n_w: int, n_rollers: int, psi: np.ndarray) -> ModelIndex:
    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    root = jid("root")
    wq = np.array([model.jnt_qposadr[jid(f"wheel{i}")] for i in range(n_w)])
    wd = np.array([model.jnt_dofadr[jid(f"wheel{i}")] for i in range(n_w)])
    if jid("roller0_0") >= 0:
        rq = np.array([[model.jnt_qposadr[jid(f"roller{i}_{k}")] for k in range(n_rollers)] for i in range(n_w)])
        rd = np.array([[model.jnt_dofadr[jid(f"roller{i}_{k}")] for k in range(n_rollers)] for i in range(n_w)])
    else:  # rollers="jointless": no roller joints
        rq = rd = np.zeros((n_w, 0), dtype=int)
    rg = np.array(
        [[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"roller{i}_{k}") for k in range(n_rollers)]
         for i in range(n_w)]
    )
    susp = [jid(f"susp{i}") for i in range(n_w)]
    has_susp = all(j >= 0 for j in susp)
    susp_q = np.array([model.jnt_qposadr[j] for j in susp], dtype=int) if has_susp else np.zeros(0, dtype=int)
    susp_d = np.array([model.jnt_dofadr[j] for j in susp], dtype=int) if has_susp else np.zeros(0, dtype=int)
    tread = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"tread{i}") for i in range(n_w)])
    tread = tread if np.all(tread >= 0) else np.zeros(0, dtype=int)
    sensor = {}
    for s in range(model.nsensor):
        sensor[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, s)] = (
            int(model.sensor_adr[s]), int(model.sensor_dim[s]))
    return ModelIndex(
        n_w=n_w, n_rollers=n_rollers,
        root_qpos=int(model.jnt_qposadr[root]), root_dof=int(model.jnt_dofadr[root]),
        pendulum_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pendulum"),
        wheel_bodies=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"wheel{i}") for i in range(n_w)]),
        wheel_qpos=wq, wheel_dof=wd, roller_qpos=rq, roller_dof=rd, roller_geoms=rg,
        roller_psi=psi.copy(),
        actuators=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"motor{i}") for i in range(n_w)]),
        floor_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor"),
        imu_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu"),
        sensor=sensor, susp_qpos=susp_q, susp_dof=susp_d, tread_geoms=tread,
    )
