"""The state one command's run shares between its layers (no imports: io_util, job and the
CLI all read it).

``LANDED`` is not empty once the command's outputs are in place (:func:`pqcad.io_util.file_set`
renamed its set, or :class:`pqcad.job.Job` swapped its folder in): a SIGINT or SIGTERM after
that is ignored by :func:`pqcad.job.handle_signals`, the run is finished and keeps its exit
status."""
from __future__ import annotations

LANDED: list = []
