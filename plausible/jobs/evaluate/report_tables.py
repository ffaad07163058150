"""The report's tables: Table I per category and object beside the paper's values, and the
summary over all images, in Markdown, from :func:`plausible.jobs.evaluate.poses.evaluate` results.

Rows and cells are plain strings; the method and category orders (:data:`METHOD_ORDER`,
:data:`CATEGORY_ORDER`) and the goal (:data:`GOAL_POSITION_CM`, :data:`GOAL_ROTATION_DEG`) are
also the plots' (:mod:`plausible.jobs.evaluate.report_plots`).
"""

from __future__ import annotations

from plausible.pipeline.evaluation import pose_errors
from plausible.pipeline.pose.methods import METHODS

# The paper's Table I, mean position error (cm) of PI-PF per scene category (a range where the
# paper reports several objects or scenes of the category). The split of a range over the
# category's objects is not recorded here, so every object row of the category shows the range.
PAPER_POSITION_CM = {"touching": (1.8, 1.8), "stacked": (2.2, 2.2), "slant": (3.1, 4.4), "occluded": (2.8, 4.2)}
METHOD_ORDER = list(METHODS)  # the method registry's order
# the paper's, then the generator's extra and its harder ones
CATEGORY_ORDER = ["touching", "stacked", "slant", "occluded", "clutter", "clutter6", "clutter8", "mixed"]
GOAL_POSITION_CM = 1.0  # the project's goal: an estimate within 1 cm ...
GOAL_ROTATION_DEG = 5.0  # ... and 5 degrees (symmetric geodesic rotation error) of the truth
PASS, FAIL = "✓", "✗"


def ordered_methods(methods) -> list[str]:
    """``methods`` in :data:`METHOD_ORDER`, then any others in the order given."""
    methods = list(methods)
    return [m for m in METHOD_ORDER if m in methods] + [m for m in methods if m not in METHOD_ORDER]


def ordered_categories(categories) -> list[str]:
    """``categories`` in the paper's order (:data:`CATEGORY_ORDER`), then any others alphabetically."""
    cats = set(categories)
    return [c for c in CATEGORY_ORDER if c in cats] + sorted(cats - set(CATEGORY_ORDER))


def category_roles(category: str, dataset_info: dict, instances: list[dict]) -> list[str]:
    """The object roles of ``category`` present in ``instances``: in the order the generator lists
    them in ``dataset_info`` (e.g. stacked: bottom, top), then any others alphabetically."""
    present = {x["role"] for x in instances if x["category"] == category}
    order: list[str] = []
    for _, meta in sorted(dataset_info.get("scenes", {}).items(), key=lambda kv: int(kv[0])):
        if meta.get("category") == category:
            for r in meta.get("roles", []):
                if r in present and r not in order:
                    order.append(r)
    return order + sorted(present - set(order))


def paper_cell(category: str) -> str:
    """The paper's PI-PF position error (cm) of ``category`` as a table cell: ``-`` if it has none."""
    paper = PAPER_POSITION_CM.get(category)
    if paper is None:
        return "-"
    return f"{paper[0]}" if paper[0] == paper[1] else f"{paper[0]}-{paper[1]}"


def passes(s: dict) -> bool:
    """Whether a :func:`pose_errors.summarize` group meets the goal: mean position error at most
    :data:`GOAL_POSITION_CM` and mean geodesic rotation error at most :data:`GOAL_ROTATION_DEG`."""
    return bool(
        s.get("n") and s["position_cm_mean"] <= GOAL_POSITION_CM and s["rotation_deg_mean"] <= GOAL_ROTATION_DEG
    )


def table_rows(reports: dict[str, dict], dataset_info: dict) -> list[dict]:
    """The rows of Table I in display order.

    Parameters
    ----------
    reports : {method: :func:`evaluate_poses.evaluate` result}
    dataset_info : the dataset's ``dataset_info.json`` (``{}`` without one): the roles' order

    Returns
    -------
    list of dict
        ``category``, ``object`` (a role, or ``all`` for the whole category; a category of one
        role has only its ``all`` row), ``n`` (objects in the group, the most of any method),
        ``paper`` (the cell text of the paper's value) and ``stats`` ({method:
        :func:`pose_errors.summarize` of the group}).
    """
    methods = ordered_methods(reports)
    instances = [x for m in methods for x in reports[m]["instances"]]
    rows = []
    for c in ordered_categories({x["category"] for x in instances}):
        roles = category_roles(c, dataset_info, instances)
        for role in (roles if len(roles) > 1 else []) + ["all"]:
            stats = {
                m: pose_errors.summarize(
                    [x for x in reports[m]["instances"] if x["category"] == c and role in ("all", x["role"])]
                )
                for m in methods
            }
            rows.append(
                {
                    "category": c,
                    "object": role,
                    "n": max(s["n"] for s in stats.values()),
                    "paper": paper_cell(c),
                    "stats": stats,
                }
            )
    return rows


def position_cell(s: dict) -> str:
    """Pass mark, mean position error (cm) and its variance (``-`` unless there are 2 or more objects)."""
    if not s.get("n"):
        return "-"
    var = f"{s['position_cm_var']:.2f}" if s["n"] > 1 else "-"
    return f"{PASS if passes(s) else FAIL} {s['position_cm_mean']:.2f} ({var})"


def rotation_cell(s: dict, n_row: int) -> str:
    """Mean roll/pitch/yaw errors and, in brackets, the mean geodesic error (deg); the method's own
    object count where it differs from the row's."""
    if not s.get("n"):
        return "-"
    out = f"{s['roll_deg_mean']:.1f}/{s['pitch_deg_mean']:.1f}/{s['yaw_deg_mean']:.1f} ({s['rotation_deg_mean']:.1f})"
    return out + (f" n={s['n']}" if s["n"] != n_row else "")


def table_one(reports: dict[str, dict], dataset_info: dict) -> str:
    """Markdown Table I: per category and object role, the object count, the paper's PI-PF
    position error, and per method a pass mark, position error mean (variance) and rotation
    error means."""
    methods = ordered_methods(reports)
    head = (
        "| category | object | n | paper PI-PF pos cm | "
        + " | ".join(f"{m} pos cm (var) | {m} r/p/y (geo) deg" for m in methods)
        + " |"
    )
    lines = [head, "|" + "---|" * (4 + 2 * len(methods))]
    previous = None
    for row in table_rows(reports, dataset_info):
        cells = []
        for m in methods:
            cells += [position_cell(row["stats"][m]), rotation_cell(row["stats"][m], row["n"])]
        cat = row["category"] if row["category"] != previous else ""
        previous = row["category"]
        lines.append(f"| {cat} | {row['object']} | {row['n']} | {row['paper']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TABLE_ONE_LEGEND = (
    f"n: objects in the group. Position error: mean (variance) in cm, the variance only where n > 1. "
    f"r/p/y (geo): mean roll / pitch / yaw errors and, in brackets, the mean symmetric geodesic rotation "
    f"error, in degrees. {PASS}: the group's mean position error is at most {GOAL_POSITION_CM:g} cm and its mean "
    f"geodesic rotation error at most {GOAL_ROTATION_DEG:g} deg (the project's goal); {FAIL}: not. "
    "A category of one kind of object has only its `all` row. Paper: PI-PF's mean position error in the paper's "
    "Table I for the category, a range where the paper reports several objects of it (shown on each of its rows)."
)


def summary_table(reports: dict[str, dict]) -> str:
    """Markdown: one row per method over all images."""
    lines = [
        "| method | objects | pos cm mean | pos cm median | geodesic deg mean | ADD-S mm | within 1 cm & 5 deg | "
        "confidence | ambiguous | depth explained | "
        "penetration mm | displacement 1 s mm | unsupported | implausible images | s / image | evaluations / image |",
        "|" + "---|" * 16,
    ]
    nan = float("nan")
    for m in ordered_methods(reports):
        s = reports[m]["all"]
        if not s.get("n"):
            lines.append(f"| {m} | 0 |" + " - |" * 14)
            continue
        conf = f"{s['confidence_mean']:.2f} | {s['ambiguous']}" if "confidence_mean" in s else "- | -"
        expl = (
            f"{s['explained_share_mean']:.0%} (min {s['explained_share_min']:.0%})"
            if "explained_share_mean" in s
            else "-"
        )
        lines.append(
            f"| {m} | {s['n']} | {s['position_cm_mean']:.2f} | {s['position_cm_median']:.2f} | "
            f"{s['rotation_deg_mean']:.1f} | {s['add_s_mm_mean']:.1f} | {s['within_1cm_5deg']:.0%} | "
            f"{conf} | {expl} | "
            f"{s.get('max_penetration_mm_mean', nan):.1f} | "
            f"{s.get('displacement_1s_mm_mean', nan):.1f} | {s.get('unsupported_objects', '-')} | "
            f"{s.get('implausible_images', '-')} / {s.get('images', '-')} | {s.get('time_s_mean', nan):.1f} | "
            f"{s.get('evaluations_mean', nan):.0f} |"
        )
    return "\n".join(lines)


PLAUSIBILITY_LEGEND = (
    "Plausibility: largest penetration between objects or with the table, largest displacement after 1 s of "
    "simulation from the estimate, objects more than 5 mm above anything that could hold them up (floating). "
    "An image is implausible "
    "with penetration > 5 mm, displacement > 10 mm or a floating object. "
    "Confidence: the mean over objects of 1 / (1 + exp(-margin)), the margin being the log-likelihood the "
    "estimate is ahead of the best scored scene that puts that object more than 2 cm or 15 deg elsewhere "
    "(0.5: a tie); ambiguous: objects below 0.9. Depth explained: the share of the observed points on the "
    "table within 1 cm of an estimated object, the mean over images and the lowest image's (unlisted "
    "objects on the table lower it too)."
)
