"""Configuration of the estimator: frozen dataclasses with their defaults explained."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from plausible.pipeline.events import MovedRule
from plausible.pipeline.pose.hypotheses import HypothesisConfig


@dataclass(frozen=True)
class PhysicsConfig:
    """Physical projection: simulate a hypothesis under gravity until it is at rest."""

    time_step_s: float = 1.0 / 240.0  # pybullet's default step; 1/120 leaves contacts 5-10 mm deep
    max_time_s: float = 0.4  # the paper's h (1 s there): simulate at most this long. The 10 % of clutter
    #                          hypotheses that are not at rest by 0.4 s took 59 % of the physics time at 1 s;
    #                          what is reported is tested and re-settled for 1 s at the end (final_check)
    min_time_s: float = 0.02  # always simulate this long before the first rest test
    rest_linear_m_s: float = 0.01  # at rest: every object slower than 1 cm/s ...
    rest_angular_rad_s: float = 0.05  # ... and turning slower than ~3 deg/s
    check_every_steps: int = 3  # how often the rest test runs
    solver_iterations: int = 50  # pybullet's default; 20 lets a lid on a small support sink 3-5 mm, and rest later
    table_friction: float = 1.0  # bullet multiplies frictions: 1.0 lets each object's own friction rule
    gravity_m_s2: float = 9.81
    analytic_drop: bool = True  # objects first fall straight down to what holds them up (pose.settling)
    analytic_topple: bool = True  # a box alone on the table rolls quasi-statically onto a face first
    linear_damping: float = 0.2  # per-body velocity damping (pybullet's default 0.04): a projection
    angular_damping: float = 0.6  # seeks the nearest rest, not a bounce; 0.2/0.6 halves the motion left

    @classmethod
    def plain(cls, **changes) -> PhysicsConfig:
        """Bullet's own dynamics, nothing done analytically: what the generators settle scenes with
        and the evaluation tests an estimate's stability with (pybullet's default solver and
        damping, rest tested every 6 steps after 0.05 s, for at most 1 s)."""
        base = dict(
            max_time_s=1.0,
            min_time_s=0.05,
            check_every_steps=6,
            solver_iterations=50,
            analytic_drop=False,
            analytic_topple=False,
            linear_damping=0.04,
            angular_damping=0.04,
        )
        return cls(**{**base, **changes})


@dataclass(frozen=True)
class FinalCheckConfig:
    """The physical check of a final estimate (``ParticleEvaluator.final_check``): ``rest_s`` of
    plain simulation (``PhysicsConfig.plain``, the evaluation's dynamics) from the estimate at rest
    tells how far each object moves; a scene that moves more than ``rest_tol_m`` is replaced by the
    state that simulation left it in and tested again, up to ``resettle_rounds`` times."""

    rest_s: float = 1.0  # simulated seconds of the test (the evaluation's 1 s)
    rest_tol_m: float = 0.005  # at rest: moves at most 5 mm in rest_s (the clutter goal; the evaluation flags > 10 mm)
    resettle_rounds: int = 2  # a moving estimate is re-settled at most this many times (0: only tested and
    #                           flagged); methods without projection (pf, icp) are only tested


@dataclass(frozen=True)
class SegmentationConfig:
    """How the observed surface above the table is cut into smooth segments
    (``pipeline/pose/surface_segments.py``), which the likelihood's segment accounting reads."""

    depth_jump_m: float = 0.006  # neighbouring pixels further apart in depth than this ...
    depth_jump_per_m: float = 0.012  # ... plus this per metre of depth are across a depth edge
    normal_step_px: int = 2  # normals from the points this many (window) pixels away
    crease_deg: float = 60.0  # neighbours whose normals turn more than this are across a crease (noisy real
    #                           normals turn 30-40 degrees between neighbours on a smooth curved surface)
    colour_edge: float = 0.12  # a pixel where the smoothed RGB (0-1) changes by more than this (Euclidean) across
    #                           two pixels is on a colour edge (surface_segments.colour_edges); 0: no colour
    #                           edges (a frame without RGB has none)
    colour_sigma_px: float = 0.7  # the RGB is smoothed by a Gaussian of this many window pixels first (print
    #                               and texture inside an object should not cut it)
    min_pixels: int = 12  # smaller segments are noise or slivers: their pixels are scored as if unsegmented
    fill_px: float = 2.0  # crease and colour-edge pixels and slivers take the nearest segment's label this close


@dataclass(frozen=True)
class LikelihoodConfig:
    """Depth-image likelihood: the paper's sum of squared differences over valid pixels, with the
    segment accounting of :class:`SegmentationConfig`'s segments (``likelihood.segment_penalty``)."""

    max_pixels: int = 24000  # the compared window (objects' region) is downsampled by block medians
    #                          until it has at most this many pixels
    roi_margin_px: int = 40  # the window pads the observed objects' region by this many pixels
    sigma_m: float = 0.01  # per-pixel standard deviation of the log-likelihood -SSD / (2 sigma^2)
    clip_m: float = 0.05  # per-pixel difference is clipped here: one wrong pixel costs at most (5 cm)^2
    pixel_weight: float = 0.05  # multiplies -SSD/(2 sigma^2); neighbouring pixels are far from independent
    occluder_clip_m: float = 0.02  # a reading nearer than the render (an unlisted occluder or distractor, or
    #                                nothing rendered there) costs at most this (likelihood.robust_differences):
    #                                a listed box is not pulled onto an unlisted one; 0.05 (= clip_m) is the
    #                                paper's symmetric clipped SSD
    renderer: str = "auto"  # "auto": every shape ray cast (boxes and cylinders exactly, pipeline.raycast;
    #                         other meshes with open3d, workers.mesh_raycast); "pyrender": always pyrender
    partial_clip_m: float = 0.0  # > 0 (0.05 is the tested setting): the uncovered pixels of a segment a model
    #                              covers only in part cost up to this, not occluder_clip_m (an object does not
    #                              end in the middle of a smooth surface). 0 (default): no segment accounting,
    #                              every pixel alone as the paper. Off by default: on box clutter (seed 4242) it made
    #                              the search fail more often (62 % -> 41 % of boxes within 1 cm, 5 deg)
    partial_share: float = 0.5  # ... in full once the covered share reaches this, in proportion below it
    covered_tol_m: float = 0.05  # a segment's pixel is covered where a model is drawn at most this behind it
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)


@dataclass(frozen=True)
class FilterConfig:
    """The physics-informed particle filter (PI-PF) and its variants: the first stage of the search
    (``pipeline/pose/search.py``); what its proposals draw is :class:`ProposalConfig`."""

    n_particles: int = 64  # particles (scene hypotheses) per iteration
    initial_factor: int = 4  # the initial iteration draws this many times more (the search starts wide)
    max_iterations: int = 30  # iterations after the initial one
    min_iterations: int = 8  # never stop before this many
    patience: int = 6  # converged: best log-likelihood improved by < tol over this many iterations
    tol_loglik: float = 0.5  # ... in log-likelihood units
    sigma_pos_m: float = 0.02  # initial diffusion, position (m)
    sigma_rot_rad: float = 0.15  # initial diffusion, rotation (rad, axis-angle)
    anneal: float = 0.88  # diffusion sigmas are multiplied by this every iteration ...
    min_sigma_pos_m: float = 0.0015  # ... down to these floors
    min_sigma_rot_rad: float = 0.01
    target_ess: float = 0.5  # tempering: weights exp(beta * loglik) with beta <= 1 chosen to keep
    #                          this share of the particles' effective sample size
    hypothesis_share: float = 0.5  # in images with a model that is not a box: this share of the initial
    #                               particles draw each object from its fitted poses (pose.hypotheses), and
    #                               the refinement tries each object at each of them
    hold_unmoved: bool = False  # a proposal's objects left where its parent scene (projected) has them, and
    #                             resting on or against no moved one, held still in its projection
    #                             (pose.settling.held_objects), in every stage of the search. Off: on clutter
    #                             it saved 7 % of the physics time (most of it is in hypotheses not at rest,
    #                             not in the held bodies), and its accuracy went either way on two tuning
    #                             sets (65/52 %, 44/69 % within)
    project: bool = True  # physical projection on (PI-PF) or off (plain PF, the ablation)
    resample: bool = True  # False: particles are independent MH chains (PI-MCMC), never resampled
    mcmc_steps: int = 0  # Metropolis-Hastings moves (each projected) per particle per iteration:
    #                      PI-MCPF inside the filter, PI-MCMC's chain length per iteration


@dataclass(frozen=True)
class ProposalConfig:
    """How proposals place and move objects (``pipeline/pose/proposals.py``): the filter's moves, the
    pattern search's global rounds and the sweeps' candidates, in single images and tracked frames."""

    above_plane_m: float = 0.01  # observed points this far above the support plane are where objects are put
    explain_tol_m: float = 0.01  # an observed point within this of an object is explained by it
    move_fraction: float = 0.5  # each object of a particle moves with this probability (at least one does)
    jump_prob: float = 0.15  # a moving object is re-placed at observed points its neighbours leave unexplained
    flip_prob: float = 0.1  # ... or turned onto a random face (sometimes tilted, to lean on a neighbour) ...
    turn_prob: float = 0.1  # ... or turned 90 degrees about the vertical, else diffused
    swap_prob: float = 0.1  # a particle's move swaps the places of two of its objects instead
    hidden_prob: float = 0.2  # a placement puts the object beneath the observed surface (a hidden support)
    tilt_prob: float = 0.25  # a placement or flip tilts the object 15-60 degrees (it may lean on a neighbour)
    surface_prob: float = 0.5  # a placement lays a face on the plane of the observed points around it
    segment_prob: float = 0.3  # a placement lays the object with a face on an observed planar patch of
    #                            about that face's size (pose.segments), patches others leave free first


@dataclass(frozen=True)
class PatternSearchConfig:
    """A pattern search over objects' poses (``pipeline/pose/search.py`` :class:`PatternSearch`): each
    round moves every searched object by +-``step_m`` along and +-``step_rad`` about the world axes, keeps
    the best scene when it gains, and halves both steps when no move gains. The defaults are the
    refinement after the filter; a sweep polishes and a tracked frame refines with their own instances."""

    rounds: int = 12  # at most this many rounds (0: the stage is off) ...
    step_m: float = 0.008  # ... starting with these steps ...
    step_rad: float = 0.08
    min_step_m: float = 0.0005  # ... until the position step is below this (0: only ``rounds`` ends it)
    global_every: int = 3  # every this many rounds (from the first) the round also re-places each object,
    #                        turns it, tips it, swaps and exchanges pairs (pose.refinement.global_moves;
    #                        0: never)
    placements: int = 8  # ... re-placing each object this many ways


@dataclass(frozen=True)
class SweepConfig:
    """Object-wise sweeps (``pipeline/pose/sweep.py``): each object in turn, the rest held, scored at its
    global moves, the ``keep`` best polished by a pattern search, the best polished scene kept if it gains."""

    sweeps: int = 1  # sweeps over all the objects, one after another (0: off)
    keep: int = 3  # a swept object's best this many distinct global moves ...
    placements: int = 16  # ... among its re-placements on free points (this many), turns, tips, exchanges
    # ... each polished by a pattern search of the objects it moved (4 rounds, the refinement's first steps,
    # shared by the candidates, no step floor, no global moves) before they are compared
    polish: PatternSearchConfig = PatternSearchConfig(rounds=4, min_step_m=0.0, global_every=0)
    polish_margin: float = 80.0  # a candidate scoring more than this below the estimate is not polished (on
    #                              tuning scenes polishing gained at most ~65; on real frames no candidate
    #                              more than ~40 below won)


@dataclass(frozen=True)
class SupportTreeConfig:
    """The search over which object stands where, built from the support up (``pipeline/pose/support_tree.py``):
    a beam search that places one object per level on the table or on the objects placed before it."""

    beam: int = 4  # partial scenes kept at each level (0: the stage is off)
    placements: int = 3  # re-placements on the free points tried per object and partial scene, besides its
    #                      best-matching free patches and its fitted hypotheses
    distinct_m: float = 0.02  # two partial scenes are one when their placed boxes' corners are this close
    margin: float = 150.0  # a child scoring more than this below its level's best is pruned (a bound: the
    #                        objects still to place cannot explain more than they cover)
    project_partial: bool = False  # False: a partial scene is scored as placed, unprojected (a quarter of
    #                                the cost; a top box may be placed before what holds it up), and only
    #                                the complete scenes of the last level are projected; True: every child
    #                                is projected with its parent's objects held


@dataclass(frozen=True)
class TrackingConfig:
    """Sequences: each frame estimated from the last one's scene (``pipeline/pose/tracking.py``)."""

    mode: str = "auto"  # "auto": frame by frame in datasets marked "sequence": true (FORMATS.md), else every
    #                     image alone; "on": every scene's images are frames in im_id order; "off": never
    seen_through_tol_m: float = 0.015  # the depth reads this much farther than an object's surface: seen through
    changed_share: float = 0.2  # an object seen through on this share of its visible surface may have moved
    veto_share: float = 0.5  # ... and on this share it is not there: a tracked frame's estimate never has it so
    # every present object of the carried scene refined: 2 rounds from half a single image's first steps,
    # no global moves, no step floor
    refinement: PatternSearchConfig = PatternSearchConfig(
        rounds=2, step_m=0.004, step_rad=0.04, min_step_m=0.0, global_every=0
    )
    # the suspects' sweep, lighter than a single image's (a frame changes little): 2 kept, polished 3 rounds
    sweep: SweepConfig = SweepConfig(keep=2, polish=PatternSearchConfig(rounds=3, min_step_m=0.0, global_every=0))
    added_points: int = 150  # away objects are looked for when this many observed points are newly unexplained
    #                          (none of the last frame's unexplained ones within 1.5 cm: not an unlisted object)
    revisit: int = 1  # a frame with no suspect sweeps this many of its objects instead, in turn (over the still
    #                   frames the estimate gets the search a single image gets; what that changes is no event)
    doubt_share: float = 0.05  # ... and first the one seen through most, when on more than this share
    hypotheses: bool = False  # fit the models to the frame's segments (pose_hypotheses), as a single image does:
    #                           off, a tracked frame's relocations fit the free points where objects may have gone
    #                           (on a 5-box tuning frame the hypotheses took 3.0 s of 7.9)
    moved: MovedRule = field(default_factory=MovedRule)  # when a present object moved (pipeline/events.py)

    def __post_init__(self):
        if self.mode not in ("auto", "on", "off"):
            raise ValueError(f"sequence.mode must be 'auto', 'on' or 'off', not {self.mode!r}")


@dataclass(frozen=True)
class EstimatorConfig:
    """Everything an estimation run is configured with."""

    method: str = "pipf"
    seed: int = 0
    refine_given_plane: bool = True  # a given world frame a few degrees or cm off the observed table is
    #                                  moved onto it (pipeline.support_plane.refine_world_frame)
    filter: FilterConfig = field(default_factory=FilterConfig)
    proposals: ProposalConfig = field(default_factory=ProposalConfig)
    refinement: PatternSearchConfig = field(default_factory=PatternSearchConfig)  # after the filter
    sweep: SweepConfig = field(default_factory=SweepConfig)  # after the refinement (off when it is)
    tree: SupportTreeConfig = field(default_factory=SupportTreeConfig)  # before the filter (off with beam 0)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    likelihood: LikelihoodConfig = field(default_factory=LikelihoodConfig)
    hypotheses: HypothesisConfig = field(default_factory=HypothesisConfig)
    final: FinalCheckConfig = field(default_factory=FinalCheckConfig)
    sequence: TrackingConfig = field(default_factory=TrackingConfig)

    def to_dict(self) -> dict:
        """Plain nested dict (for run.json)."""
        return asdict(self)


_PROPOSAL_FIELDS = ("above_plane_m", "explain_tol_m", "move_fraction", "jump_prob", "flip_prob", "turn_prob")
_PROPOSAL_FIELDS += ("swap_prob", "hidden_prob", "tilt_prob", "surface_prob", "segment_prob")
# The fields that moved when the configuration was split by concept (old dotted path -> new one): a
# run.json or --config file written before names the old ones (:func:`renamed_overrides`).
RENAMED_FIELDS = {
    **{f"filter.{name}": f"proposals.{name}" for name in _PROPOSAL_FIELDS},
    "filter.refine_iterations": "refinement.rounds",
    "filter.refine_step_m": "refinement.step_m",
    "filter.refine_step_rad": "refinement.step_rad",
    "filter.refine_min_step_m": "refinement.min_step_m",
    "filter.refine_global_every": "refinement.global_every",
    "filter.refine_placements": "refinement.placements",
    "filter.sweeps": "sweep.sweeps",
    "filter.sweep_keep": "sweep.keep",
    "filter.sweep_polish": "sweep.polish.rounds",
    "sequence.refine_rounds": "sequence.refinement.rounds",
    "sequence.refine_step_m": "sequence.refinement.step_m",
    "sequence.refine_step_rad": "sequence.refinement.step_rad",
    "sequence.sweep_keep": "sequence.sweep.keep",
    "sequence.sweep_polish": "sequence.sweep.polish.rounds",
    "sequence.moved_m": "sequence.moved.position_m",
    "sequence.moved_deg": "sequence.moved.turn_deg",
}


def renamed_overrides(overrides: dict) -> tuple[dict, list[tuple[str, str]]]:
    """``overrides`` (nested as in run.json's ``config``) with every field of :data:`RENAMED_FIELDS`
    moved to its new place, and the (old, new) paths it moved (``[]``: none). A field whose new place is
    not an object stays where it is (the overrides then name it as unknown)."""
    out = _copy_nested(overrides)
    found = []
    for old, new in RENAMED_FIELDS.items():
        *parents, leaf = old.split(".")
        *new_parents, new_leaf = new.split(".")
        holder = _dict_at(out, parents)
        if holder is None or leaf not in holder:
            continue
        target = _dict_at(out, new_parents, create=True)
        if target is not None:
            target.setdefault(new_leaf, holder.pop(leaf))
            found.append((old, new))
    return out, found


def _dict_at(d, keys: list[str], create: bool = False) -> dict | None:
    """The dict at ``keys`` inside the nested dicts ``d`` (made on the way when ``create``), or None."""
    for key in keys:
        if not isinstance(d, dict):
            return None
        d = d.setdefault(key, {}) if create else d.get(key)
    return d if isinstance(d, dict) else None


def _copy_nested(d):
    """A copy of the nested dicts of ``d`` (other values shared)."""
    return {k: _copy_nested(v) for k, v in d.items()} if isinstance(d, dict) else d
