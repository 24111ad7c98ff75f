"""Logging for fem-drum: the ``fem_drum`` logger, a rank-0 filter, one progress reporter.

Every module logs through ``logging.getLogger("fem_drum.<module>")`` (or
:func:`get_logger`).  Under ``mpirun`` only rank 0 emits records, unless a record is
marked ``extra={"all_ranks": True}``.  :func:`configure` is what the command line's
``--quiet`` / ``--verbose`` call; a library user who never calls it gets Python's
defaults (warnings and errors only, on stderr).

Levels: WARNING and above — problems; INFO — what a run does (banner, progress,
summary); DEBUG — per-step and per-iteration detail.
"""

from __future__ import annotations

import logging
import sys
import time as _time

LOGGER_NAME = "fem_drum"


def _rank() -> int:
    try:
        from mpi4py import MPI
    except ImportError:  # the light modules (scene, references) work without MPI
        return 0
    return MPI.COMM_WORLD.rank


class RankZeroFilter(logging.Filter):
    """Let records through on rank 0 only (or those marked ``all_ranks``)."""

    def __init__(self, rank: int | None = None):
        super().__init__()
        self.rank = _rank() if rank is None else rank

    def filter(self, record: logging.LogRecord) -> bool:
        return self.rank == 0 or getattr(record, "all_ranks", False)


def get_logger(name: str = "") -> logging.Logger:
    """The ``fem_drum`` logger, or its child ``fem_drum.<name>``, with a rank-0 filter
    of its own: also a library user who never calls :func:`configure` (Python's
    last-resort handler) sees each warning once under ``mpirun``, not once per rank."""
    logger = logging.getLogger(f"{LOGGER_NAME}.{name}" if name else LOGGER_NAME)
    if not any(isinstance(f, RankZeroFilter) for f in logger.filters):
        logger.addFilter(RankZeroFilter())
    return logger


def configure(verbosity: int = 0, stream=None) -> logging.Logger:
    """Route fem-drum's records to ``stream`` (stdout) as plain lines, rank 0 only.

    ``verbosity``: −1 quiet (warnings and errors), 0 normal (info), 1 verbose (debug).
    Calling it again replaces the handler (no duplicated lines).
    """
    level = {-1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG)
    logger = get_logger()
    for handler in list(logger.handlers):
        if getattr(handler, "_fem_drum", False):
            logger.removeHandler(handler)
    handler = logging.StreamHandler(stream or sys.stdout)
    handler._fem_drum = True
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.addFilter(RankZeroFilter())
    logger.addHandler(handler)
    logger.setLevel(level)
    logger.propagate = False
    return logger


class Progress:
    """Progress lines with an ETA, at most every ``every`` seconds (rank 0 logs).

    Call it with the current time ``t`` and a short status text (the time step, the
    Newton iterations, ...); ``force=True`` logs regardless of the interval.  The
    runner, the ensembles and the demos all report progress through this class.
    """

    def __init__(
        self,
        t0: float,
        t_end: float,
        every: float = 10.0,
        logger: logging.Logger | None = None,
        time_scale: float = 1.0,
        unit: str = "",
    ):
        self.t0, self.t_end, self.every = t0, t_end, every
        self.logger = logger or get_logger("progress")
        self.scale, self.unit = time_scale, unit
        self.start = self.last = _time.perf_counter()

    def __call__(self, t: float, status: str = "", force: bool = False) -> None:
        now = _time.perf_counter()
        if not force and now - self.last < self.every:
            return
        self.last = now
        done = max(t - self.t0, 1e-300)
        eta = (now - self.start) / done * max(self.t_end - t, 0.0)
        k = self.scale
        self.logger.info(
            f"t = {t * k:10.4g} / {self.t_end * k:g}{self.unit}  {status}  "
            f"wall {now - self.start:7.1f} s  eta {eta:7.0f} s"
        )
