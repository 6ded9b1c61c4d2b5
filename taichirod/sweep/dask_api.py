"""Dask distributed, imported on first use (one place: `taichirod --help` and a sweep's plan stay
fast, and a missing Dask is one clear error)."""

from __future__ import annotations

from ..errors import UserError


def distributed():
    """The `distributed` module; `UserError` with the install hint when Dask is missing."""
    try:
        import distributed as dask_distributed
    except ImportError:
        raise UserError("taichirod sweep needs Dask distributed: pip install 'taichirod[sweep]' "
                        "(or pip install 'dask[distributed]')") from None
    return dask_distributed
