"""Batch jobs: each module with a ``main()`` is a command-line job (``python -m jobs.<name>``)."""
