"""Configuration of the CasADi/IPOPT refinement: problem size, constraints, objective weights, solver."""

from __future__ import annotations

from dataclasses import dataclass, fields

from nnwarmstart.errors import InputError, check_finite_scalar

HESSIANS = ("exact", "limited-memory")
MU_STRATEGIES = ("monotone", "adaptive")
SCALINGS = ("none", "gradient-based")
SOLVERS = ("sqp", "ipopt")
QP_SOLVERS = ("qpoases", "daqp", "qrqp", "osqp", "proxqp")


@dataclass(frozen=True)
class RefinerConfig:
    """Everything that fixes the compiled NLP; one :class:`~optimizer.Refiner` per configuration.

    Problem size
        ``n_control``: control points of the seeds it accepts (``2**D + 4``; 12 for the paper's D = 3);
        ``degree``: B-spline degree (7); ``extra_knots``: knots inserted into every seed before solving
        (``BSplinePath.insert_knots``), each giving the solver one more free control point;
        ``grid_shape``: (rows, columns) of nodes of the NLP's distance field (compiled; the map is
        parameter data); ``pad_cells``: nodes of outside-the-field distance around it.
    The field (see ``optimizer.field.pooled_grid``)
        is built per call from the caller's own grid, in its frame and axes, over the band the path can
        reach: the bounding box of the seed's disc cover widened by ``user_field_slack`` [m] on a user's grid
        and by ``field_slack`` [m] on the network's own window (kept at 2 m so the window-frame results stay
        as measured: its field has 0.2 m nodes, a quarter of a 0.05 m map's, and 1 m there gave the same
        verdicts on the hard split, n = 150, for a few per cent of the refinement's time). Beyond the band the field is obstacle (``region_sdf`` and the padding count everything
        outside as occupied), so it pushes the optimizer back: a disc can move ``slack - margin`` outward
        before that wall binds, and whatever the optimizer does, ``solved`` needs the exact verification on
        the user's cells. Why 1 m on a user's grid: on network seeds (the first two hypotheses, solved
        results) refined paths stayed within 0.56 m of their seed on the 0.05 m world test split (n = 100;
        p99 0.49 m) and on the ``hard`` split (window frame, n = 150; p99 0.47 m), and the disc cover's
        bounding box grew by at most 0.45 and 0.68 m there (a disc can move 0.9 m before the band's edge
        binds); slacks of 2, 1.5, 1 and 0.75 m gave the same verdict on every problem of the 0.05 m world
        split, 1 and 2 m on the 0.1 m one and on the hard split (147 / 150 solved either way), and 1 m cuts
        the region's median area from 260 to 201 m^2 (the refinement's median by about 15 % at 0.05 m).
        Why a box and not the band's own shape: the field's cost is the feature transform, linear in the
        array's cells whatever is masked, and tiles along the path would overlap (the band's width, about
        5 m, dominates a 10-15 m path), so a mask saves nothing and tiles cost more. Its nodes are whole blocks of the
        grid's cells, the smallest block at least ``field_spacing`` [m] wide that fits the region into
        ``grid_shape``. Why these numbers: IPOPT's cost per field lookup does not depend on the node
        count, but the distance transform does (about 2 ms per 128 x 128 nodes here), and below 0.1 m
        the pooled field's conservatism (at most (k - 1) cells of the map, 0.07 m on a 0.05 m map) is
        already under the NLP's ``margin``; 256 x 256 nodes at 0.1 m cover a 25.6 m region, at 0.2 m
        51.2 m (a 0.05 m map then pools 2 x 2 cells, a 0.2 m map keeps its cells), and the
        result is verified on the native cells anyway. The field's values come from one Euclidean
        feature transform on a user's grid (``nnwarmstart.grid.region_sdf``: the grid SDF's distances in
        free space, a depth within a cell inside obstacles; about 1.1 ms for 170 x 170 nodes under load,
        where ``OccupancyGrid.sdf``'s two transforms took 3), and from the two of
        ``OccupancyGrid.sdf`` on the network's own window, whose results are kept as they were.
    Constraints
        ``n_samples``: interior parameter samples (uniform in t) at which the footprint discs and the
        speed are constrained; ``n_kappa_samples``: interior samples of the curvature constraint
        (denser near the ends, plus the goal; cheaper than disc samples, so more of them);
        ``lift_curvature``: give the curvature samples lifted variables too (sparser derivatives but a
        KKT system twice as large: measured slower); ``n_discs``: discs of ``Vehicle.disc_cover``
        (fewer are cheaper but wider than the car: 4 discs bulge 0.14 m beyond its sides, 8 discs
        0.04 m, but every cover reaches about half the width beyond the bumpers); ``margin`` [m]: clearance each disc keeps beyond its radius, covering the field's
        error and the footprint between samples; ``kappa_margin``: fraction of ``kappa_max`` kept free
        at the samples, for the curvature between them; ``softmin_beta`` [1/m]: when > 0 the discs of
        a sample form one constraint, ``-log(sum exp(-beta s_i)) / beta >= 0`` over their clearances
        ``s_i``, which is at most ``min s_i`` (conservative by at most ``log(n_discs) / beta``) and
        gives IPOPT n_discs times fewer constraints; 0 keeps one constraint per disc;
        ``end_relax_length`` [m], ``end_relax_slope``: a disc of the fixed start (goal) pose that falls
        short of the margin by ``deficit`` (the cover reaches beyond the car, so a feasible end pose close
        to an obstacle can) needs only its clearance there at that end, and the full margin again
        ``end_relax_length`` of arc length away (linearly), or sooner: within ``deficit / (end_relax_slope
        * growth)``, where ``growth`` [m/m] is how fast that disc's clearance grows as the end pose backs
        off along its heading (about 1 for a wall just ahead of the goal, 0 for one alongside), so a disc
        reaching into a wall ahead cannot sink into a neighbouring obstacle that the end pose does not touch;
        ``min_speed``: lower bound of ``|dr/dt|`` as a fraction of the seed's length, which keeps the
        parametrisation regular (no cusps, no reversal).
    Verification
        ``verify_samples``: uniform parameters at which the curvature is re-checked against
        ``kappa_max`` before a result is called ``solved``; ``verify_spacing`` [m]: the largest arc
        length between the poses at which the exact footprint rectangle is checked against the grid's own
        cells (tolerance 0: no overlap of positive area, no part off the map).
    Objective (dimensionless; each term is normalised so weights compare)
        ``w_jerk``: ``int_0^1 |r'''(t)|^2 dt`` relative to the seed's (1 at the seed), a quadratic,
        convex proxy for the change of curvature that also evens the parametrisation; ``w_smooth``:
        ``(n_kappa_samples + 1) * sum ((kappa_i+1 - kappa_i) / kappa_max)**2`` over neighbouring
        curvature samples (change of curvature; nonconvex, measured to slow IPOPT down, so 0);
        ``w_curvature``: mean of ``(kappa_i / kappa_max)**2``; ``w_length``: path length divided by
        the seed's; ``w_seed``: mean squared distance [m^2] of the free variables (control points and
        tangent lengths) from the seed's, per square metre.
    Solver (IPOPT)
        ``max_iter``; ``time_limit`` [s] per call, from its start (enforced by an iteration callback,
        see ``optimizer.refine``); ``time_limit_clock``: ``"cpu"`` (the calling thread's CPU time,
        ``time.thread_time``: results do not depend on the machine's load, nor on other busy threads
        such as torch's) or ``"wall"`` (``time.perf_counter``); ``tol`` and
        ``constr_viol_tol`` (constraint units: metres of clearance, fractions of ``kappa_max``);
        ``compl_inf_tol`` (complementarity); ``acceptable_iter``, ``acceptable_tol``,
        ``acceptable_dual_inf_tol``, ``acceptable_compl_inf_tol``: IPOPT's "acceptable" stop after
        that many consecutive iterates within these looser optimality tolerances (the constraints
        must still hold within ``constr_viol_tol``). The defaults (1 and 1e10) stop at the first
        iterate that meets every constraint: feasibility first, as a warm start needs (the objective
        then only shapes the way there); ``acceptable_iter=15, acceptable_tol=1e-6,
        acceptable_compl_inf_tol=1e-2`` optimise further (measured: about twice the time);
        ``hessian``: ``"exact"`` or ``"limited-memory"``; ``mu_strategy``; ``mu_init``;
        ``bound_push``: how far IPOPT moves the start point into the bounds (small: keeps the seed);
        ``scaling``: IPOPT's ``nlp_scaling_method`` (the NLP is scaled by construction: ``"none"``);
        ``least_squares_multipliers``: let IPOPT estimate the initial constraint multipliers by least
        squares (one extra linear solve per call); False starts them at zero; ``ipopt_options``:
        further IPOPT options as ``(name, value)`` pairs, applied last.
    Solver choice and compilation
        ``solver``: ``"sqp"`` (default) solves first with :class:`optimizer.sqp.DenseSQP` on the unlifted
        NLP (``nx`` variables, dense QP by the CasADi conic plugin ``sqp_qpsol``, at most
        ``sqp_max_iter`` QPs, ``sqp_samples`` disc samples, None: ``n_samples``); when it fails or its path
        fails the exact verification, again with ``sqp_retry_samples`` samples (None: twice as many; 0: no
        retry) from its last point, then
        IPOPT on the lifted NLP with ``n_samples`` samples; ``"ipopt"`` uses IPOPT alone. Whatever solver
        gave it, a path that passes the exact verification is ``solved`` (the NLP's margins are stricter
        than feasibility). On the test split's network seeds the SQP solves in a median of 0 iterations (the
        seed already meets the constraints) and 0.4 ms, IPOPT in 3 iterations and 10-15 ms.
        ``compile``: evaluate the SQP's functions as gcc-compiled C (``optimizer.compiled``; 12-25 s
        once per configuration, cached on disk; measured: solver call median 0.48 -> 0.33 ms, p95 4.9 ->
        1.6 ms), with a ``CompilerWarning`` and CasADi's virtual machine when no compiler works;
        ``compile_fallback``: compile the retry SQP's and IPOPT's functions too (IPOPT's take 60-80 s
        once: they are large; both run on few calls).
    """

    n_control: int = 12
    degree: int = 7
    extra_knots: int = 0
    grid_shape: tuple[int, int] = (256, 256)
    pad_cells: int = 16
    field_spacing: float = 0.1
    field_slack: float = 2.0
    user_field_slack: float = 1.0
    n_samples: int = 24
    n_kappa_samples: int = 48
    lift_curvature: bool = False
    n_discs: int = 8
    verify_samples: int = 2048
    verify_spacing: float = 0.05
    end_relax_length: float = 2.0
    end_relax_slope: float = 0.8
    margin: float = 0.1
    softmin_beta: float = 30.0
    kappa_margin: float = 0.03
    min_speed: float = 0.1
    w_jerk: float = 0.1
    w_smooth: float = 0.0
    w_curvature: float = 0.0
    w_length: float = 0.1
    w_seed: float = 1.0
    max_iter: int = 100
    time_limit: float = 0.1
    time_limit_clock: str = "cpu"
    tol: float = 1e-4
    constr_viol_tol: float = 1e-4
    compl_inf_tol: float = 1e-4
    acceptable_iter: int = 1
    acceptable_tol: float = 1e10
    acceptable_dual_inf_tol: float = 1e10
    acceptable_compl_inf_tol: float = 1e10
    hessian: str = "exact"
    mu_strategy: str = "monotone"
    mu_init: float = 1e-2
    bound_push: float = 1e-6
    scaling: str = "none"
    least_squares_multipliers: bool = False
    compile: bool = True
    compile_fallback: bool = False
    solver: str = "sqp"
    sqp_samples: int | None = None
    sqp_retry_samples: int | None = None
    sqp_qpsol: str = "daqp"
    sqp_max_iter: int = 20
    ipopt_options: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        ints = {"n_control": 8, "degree": 2, "extra_knots": 0, "pad_cells": 3, "n_samples": 2, "n_kappa_samples": 2,
                "n_discs": 1, "max_iter": 1, "sqp_max_iter": 1, "verify_samples": 2, "acceptable_iter": 0}
        for name, low in ints.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise InputError(f"RefinerConfig.{name} must be an integer >= {low}, got {v!r}")
        if self.n_control < self.degree + 1:
            raise InputError(f"RefinerConfig.n_control ({self.n_control}) must exceed the degree ({self.degree})")
        shape = self.grid_shape
        if (not isinstance(shape, tuple) or len(shape) != 2
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 2 for s in shape)):
            raise InputError(f"RefinerConfig.grid_shape must be a tuple of two integers >= 2, got {shape!r}")
        for f in fields(self):
            if f.type == "float":
                v = check_finite_scalar(getattr(self, f.name), f"RefinerConfig.{f.name}")
                object.__setattr__(self, f.name, v)
        for name in ("margin", "field_slack", "user_field_slack", "end_relax_length", "softmin_beta", "w_jerk", "w_smooth",
                     "w_curvature", "w_length", "w_seed"):
            if getattr(self, name) < 0:
                raise InputError(f"RefinerConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("time_limit", "field_spacing", "verify_spacing", "end_relax_slope", "tol", "constr_viol_tol",
                     "compl_inf_tol", "acceptable_tol", "acceptable_dual_inf_tol",
                     "acceptable_compl_inf_tol", "mu_init", "bound_push", "min_speed"):
            if getattr(self, name) <= 0:
                raise InputError(f"RefinerConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.kappa_margin < 1:
            raise InputError(f"RefinerConfig.kappa_margin must lie in [0, 1), got {self.kappa_margin}")
        opts = self.ipopt_options
        if not isinstance(opts, tuple) or not all(isinstance(o, tuple) and len(o) == 2 and isinstance(o[0], str) for o in opts):
            raise InputError(f"RefinerConfig.ipopt_options must be a tuple of (name, value) pairs, got {opts!r}")
        if not isinstance(self.lift_curvature, bool):
            raise InputError(f"RefinerConfig.lift_curvature must be a bool, got {self.lift_curvature!r}")
        if not isinstance(self.compile, bool):
            raise InputError(f"RefinerConfig.compile must be a bool, got {self.compile!r}")
        if not isinstance(self.least_squares_multipliers, bool):
            raise InputError(f"RefinerConfig.least_squares_multipliers must be a bool, got {self.least_squares_multipliers!r}")
        for name, low in (("sqp_samples", 2), ("sqp_retry_samples", 0)):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < low):
                raise InputError(f"RefinerConfig.{name} must be None or an integer >= {low}, got {v!r}")
        if not isinstance(self.compile_fallback, bool):
            raise InputError(f"RefinerConfig.compile_fallback must be a bool, got {self.compile_fallback!r}")
        if self.solver not in SOLVERS:
            raise InputError(f"RefinerConfig.solver must be one of {SOLVERS}, got {self.solver!r}")
        if self.sqp_qpsol not in QP_SOLVERS:
            raise InputError(f"RefinerConfig.sqp_qpsol must be one of {QP_SOLVERS}, got {self.sqp_qpsol!r}")
        if self.time_limit_clock not in ("cpu", "wall"):
            raise InputError(f"RefinerConfig.time_limit_clock must be 'cpu' or 'wall', got {self.time_limit_clock!r}")
        if self.hessian not in HESSIANS:
            raise InputError(f"RefinerConfig.hessian must be one of {HESSIANS}, got {self.hessian!r}")
        if self.scaling not in SCALINGS:
            raise InputError(f"RefinerConfig.scaling must be one of {SCALINGS}, got {self.scaling!r}")
        if self.mu_strategy not in MU_STRATEGIES:
            raise InputError(f"RefinerConfig.mu_strategy must be one of {MU_STRATEGIES}, got {self.mu_strategy!r}")

    @property
    def sqp_sample_counts(self) -> tuple[int, ...]:
        """Disc samples of the SQP and of its retry (none when ``sqp_retry_samples`` is 0)."""
        first = self.n_samples if self.sqp_samples is None else self.sqp_samples
        retry = 2 * first if self.sqp_retry_samples is None else self.sqp_retry_samples
        return (first, retry) if retry else (first,)
