"""Parameter sweeps of the rkdms FMU with fmpy, scheduled by Dask (distributed). See README.md."""
from .spec import SweepError, load  # noqa: F401
