"""Synthetic scene generators, deterministic for a seed (bit for bit).

``generate_scene(name, seed, params)`` dispatches on the generator's name. Each generator
checks its parameters first and raises :class:`GeneratorParamError` (a ``ValueError``)
naming the parameter at fault, so a mission file can point at ``scene.<param>``.

Generators:

``blobs``
    A true intensity made of a few random anisotropic Gaussians plus a small floor;
    targets drawn from it; a coarse, imperfect prior derived from it. See :func:`blobs`.
``intertidal``
    A tidal-flat DEM (synthetic, or a real one via ``dem``) and a Poisson occurrence
    quadratic in normalised elevation plus a slope term; coarse, rough or adversarial
    prior. See :mod:`gcs.mission.generators.intertidal`.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from gcs.mission._fields import show
from gcs.mission.generators.blobs import blobs, blobs_truth_density, check_blobs
from gcs.mission.generators.common import MAX_CELLS, GeneratorParamError
from gcs.mission.generators.intertidal import check_intertidal, intertidal
from gcs.mission.scene import Scene

__all__ = ["GENERATOR_NAMES", "MAX_CELLS", "GeneratorParamError", "blobs",
           "blobs_truth_density", "check_generator_params", "generate_scene", "intertidal"]


@dataclass(frozen=True, kw_only=True)
class _Generator:
    check: Callable[[Any, Mapping[str, Any]], object]
    make: Callable[..., Scene]


_GENERATORS: dict[str, _Generator] = {
    "blobs": _Generator(check=check_blobs, make=blobs),
    "intertidal": _Generator(check=check_intertidal, make=intertidal),
}
#: names of the known generators
GENERATOR_NAMES: tuple[str, ...] = tuple(_GENERATORS)


def _lookup(generator: Any) -> _Generator:
    if isinstance(generator, str) and generator in _GENERATORS:
        return _GENERATORS[generator]
    reason = f"expected one of {', '.join(GENERATOR_NAMES)}, got {show(generator)}"
    if isinstance(generator, str):
        close = difflib.get_close_matches(generator, GENERATOR_NAMES, n=1)
        if close:
            reason += f" (did you mean {close[0]!r}?)"
    raise GeneratorParamError("generator", f"unknown scene generator: {reason}")


def check_generator_params(generator: str, seed: int, params: Mapping[str, Any]) -> None:
    """Raise GeneratorParamError if ``generate_scene`` would refuse these arguments."""
    _lookup(generator).check(seed, params)


def generate_scene(generator: str, seed: int, params: Mapping[str, Any]) -> Scene:
    """Run generator ``generator`` (one of GENERATOR_NAMES) with ``seed`` and ``params``.

    Raises GeneratorParamError (a ValueError) naming ``generator``, ``seed`` or the
    parameter at fault.
    """
    gen = _lookup(generator)
    gen.check(seed, params)
    return gen.make(seed, **params)
