"""The stroke-drawing page: a local web server on which a person annotates a dataset's images.

``plausible annotate --dataset DIR`` (:mod:`plausible.jobs.catalogue.annotate.launcher`) serves the page
(:mod:`plausible.jobs.catalogue.annotate.server`, static files in ``static/``) on 127.0.0.1 with a
per-session token. Annotations are validated and written as FORMATS.md's stroke files
(:mod:`plausible.jobs.catalogue.annotate.store`); "extract" runs the catalogue job's own worker on the
annotation and renders the closed mesh (:mod:`plausible.jobs.catalogue.annotate.preview`).
"""
