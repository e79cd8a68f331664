"""``[controller]``: which law runs (``controller.law``), its names declared once, and the baseline
laws' own gains, one sub-table each (``epivs_mj.laws``: one module per law).

The paper's law's settings are ``gains.Gains``, which ``ControllerSpec`` extends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from epivs_mj.config.gains import Gains
from epivs_mj.config.schema import setting as _f

#: The laws ``controller.law`` picks from, each with the words its doc gives it: the one
#: declaration of their names (``epivs_mj.laws`` has one module of each name).
LAW_DOCS = {
    "becerra2011": "this paper",
    "becerra2008": "two-view SMC, ref. [20]",
    "mariottini2007": "ref. [7]",
    "pbvs": "position-based",
}
LAWS = tuple(LAW_DOCS)
#: The paper's law: the default, and the one a route runs.
PAPER_LAW = LAWS[0]


def _law_list() -> str:
    """'becerra2011 (this paper), ... or pbvs (position-based)' for the doc of ``controller.law``."""
    named = [f"{name} ({doc})" for name, doc in LAW_DOCS.items()]
    return ", ".join(named[:-1]) + " or " + named[-1]


@dataclass(frozen=True)
class Becerra2008Spec:
    """The two-view SMC of ref. [20] (``laws.becerra2008``): eqs. (12)-(18) with the [controller]
    gains, then zero references past T_s; no depth step."""

    stop_px: float = _f(0.5, "stop once t >= T_s and |e23|, |e32| are both below this (px): aligned; "
                        "the depth error left is the result", gt=0.0)
    settle_s: float = _f(2.0, "... or this long after T_s at the latest (near the target the epipoles "
                         "are 0/0 and the sign() law chatters around them; 0 = stop at T_s, the "
                         "termination of sec. 3.1.3)", ge=0.0)


@dataclass(frozen=True)
class Mariottini2007Spec:
    """Ref. [7] (``laws.mariottini2007``): rotation, epipole zeroing by input-output linearization,
    feature-based depth step without rotation. Uses [controller] focal_mm, pixel_um, d23_m, v_max,
    w_max_deg."""

    rho: float = _f(16.0, "step 1 rotates until e23 = rho e32 (same sign: step 2 then backs away "
                    "while it corrects the lateral error, as ref. [7] does)", gt=1.0)
    k_rot: float = _f(2.0, "step 1 rotation gain (1/s): w = -k_rot (atan(e23/a) - atan(rho e32/a))",
                      gt=0.0)
    rot_tol_deg: float = _f(0.05, "step 1 ends when that angle error is below this (deg)", gt=0.0)
    k_e: float = _f(0.5, "step 2: both epipoles track references e(t2) exp(-k_e (t - t2)) through "
                    "the inverse of the epipole Jacobian (10) (1/s)", gt=0.0)
    k_track: float = _f(2.0, "step 2 feedback gain on the reference errors (1/s)", gt=0.0)
    align_px: float = _f(0.05, "step 2 ends when |e23| and |e32| are both below this (px)", gt=0.0)
    k_t: float = _f(5.0, "step 3 translation gain (m/s): v = -k_t s23, s23 the I2-I3 scale error "
                    "(measures.scale_error); w = 0", gt=0.0)
    stop_scale: float = _f(0.0003, "step 3 ends when |s23| falls below this", gt=0.0)


@dataclass(frozen=True)
class PbvsSpec:
    """Position-based baseline (``laws.pbvs``): the measured pose into the polar-coordinate posture
    regulator of Aicardi, Casalino, Bicchi and Balestrino (1995). Uses [controller] focal_mm,
    pixel_um (the PnP camera), v_max, w_max_deg."""

    gamma: float = _f(1.0, "gain of the distance: v = gamma e cos(alpha) (1/s); the paper asks only "
                      "gamma, k, h > 0 (gamma = 3, k = 6 overshot the target and lost the patterns "
                      "at 10 Hz with 0.1 s latency in scenarios/rendered/lab_direct.toml)", gt=0.0)
    k: float = _f(2.0, "gain of the heading-to-goal angle alpha in w (1/s)", gt=0.0)
    h: float = _f(1.0, "weight of the goal-heading angle theta in w", gt=0.0)
    stop_m: float = _f(0.005, "stop when the measured distance to the target is below this (m) ...",
                       gt=0.0)
    stop_deg: float = _f(0.2, "... and the measured heading is within this (deg)", gt=0.0)


@dataclass(frozen=True)
class ControllerSpec(Gains):
    """``[controller]``: the paper's law's settings, declared once in ``gains.Gains``, and which
    law runs (``controller.law``) with the baseline laws' own gains in sub-tables."""

    law: str = _f(PAPER_LAW, f"the control law: {_law_list()}", choices=LAWS)
    distortion: tuple = _f((0.0, 0.0, 0.0, 0.0, 0.0), "believed lens distortion [k1, k2, p1, p2, "
                           "k3] (OpenCV's model), beside the believed focal_mm; used where "
                           "vision.undistort = \"believed\"", length=5, ge=-2.0, le=2.0)
    becerra2008: Becerra2008Spec = field(default_factory=Becerra2008Spec)
    mariottini2007: Mariottini2007Spec = field(default_factory=Mariottini2007Spec)
    pbvs: PbvsSpec = field(default_factory=PbvsSpec)
