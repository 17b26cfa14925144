"""Whether JAX can start the platform it was asked for, checked before a run writes anything."""

from __future__ import annotations

import os

from otshare.errors import UserError

__all__ = ["check_platform"]


def check_platform() -> str:
    """The JAX backend this process will use (``cpu``, ``gpu``, ...); ``ValueError`` in one line
    if JAX cannot start it (e.g. ``JAX_PLATFORMS=cuda`` on a machine without a GPU or without
    JAX's CUDA plug-in, where JAX raises a bare ``AssertionError``)."""
    import jax

    try:
        jax.devices()
        return jax.default_backend()
    except Exception as err:  # noqa: BLE001 - JAX's own errors here are of several types
        asked = os.environ.get("JAX_PLATFORMS")
        what = f"the platform JAX_PLATFORMS={asked!r} asks for" if asked else "a platform"
        detail = f"{type(err).__name__}: {err}".strip().rstrip(":").splitlines()[0]
        raise UserError(f"JAX cannot start {what} ({detail}); unset JAX_PLATFORMS or set it "
                         "to cpu, or install JAX for that platform") from None
