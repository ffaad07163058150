"""Which images of a run get a recording (``--recordings``): ``all``, ``failed``, ``sample:N`` or
``none``; the default records every image of a run up to :data:`RECORD_ALL_UP_TO` images, a
sample of :data:`DEFAULT_SAMPLE` (the same on a resume) of larger ones."""

from __future__ import annotations

from plausible.jobs.estimate.steps import ImageResult
from plausible.pipeline import seeding
from plausible.pipeline.config_overrides import ConfigError
from plausible.pipeline.types import ImageKey
from plausible.schemas import estimates as S

RECORD_ALL_UP_TO = 1000  # runs of at most this many images record every image by default ...
DEFAULT_SAMPLE = 100  # ... larger ones this many, chosen by the seed


def parse_recordings(text: str) -> tuple[str, int]:
    """``--recordings``: ``all``, ``failed`` (images whose estimate did not settle or converge),
    ``sample:N`` (N images chosen by the seed) or ``none``; returns ``(mode, N)``."""
    mode, _, n = text.partition(":")
    if mode in ("all", "failed", "none") and not n:
        return mode, 0
    if mode == "sample" and n.isdigit() and int(n) > 0:
        return mode, int(n)
    raise ConfigError(f"--recordings {text}: choose all, failed, none or sample:N (N a positive integer)")


def recording_selection(text: str | None, keys: list[ImageKey], seed: int) -> tuple[str, set]:
    """The recording mode and, for ``sample:N``, the images it records (the same on a resume):
    the default is ``all`` up to ``RECORD_ALL_UP_TO`` images, else ``sample:DEFAULT_SAMPLE``."""
    if text is None:
        text = "all" if len(keys) <= RECORD_ALL_UP_TO else f"sample:{DEFAULT_SAMPLE}"
    mode, n = parse_recordings(text)
    if mode != "sample":
        return mode, set()

    def rank(k: ImageKey) -> tuple:
        return int(seeding.image_seed(seed, k.scene_id, k.im_id).generate_state(1)[0]), k.scene_id, k.im_id

    ranked = sorted(keys, key=rank)
    return mode, set(ranked[:n])


def wants_recording(mode: str, sample: set, result: ImageResult) -> bool:
    """Whether an ``ok`` result is recorded under the selection."""
    if result.status != S.STATUS_OK or mode == "none":
        return False
    if mode == "failed":
        return not (result.settled and result.converged)
    return mode == "all" or result.key in sample
