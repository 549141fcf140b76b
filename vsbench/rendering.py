"""MuJoCo rendering helpers that scenes share: a renderer with the benchmark's flags, closing it
in its own GL context, and the lights the ``lighting`` factor draws.

Scene plugins reach these through ``vsbench.api``; this module imports mujoco and numpy only
inside its functions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

# The lights of a scene with the ``lighting`` factor off: two, above the target.
FIXED_LIGHT_COLOURS = ((0.7, 0.7, 0.7), (0.4, 0.4, 0.4))
FIXED_AMBIENT = 0.15


def open_renderer(model: Any, size: int, shadows: bool) -> Any:
    """A ``mujoco.Renderer`` of ``size``² pixels with shadows as asked and no skybox."""
    import mujoco

    renderer = mujoco.Renderer(model, size, size)
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
    return renderer


def close_renderer(renderer: Any) -> None:
    """Close a ``mujoco.Renderer`` in its own GL context.

    ``Renderer.close`` frees its GL objects (textures, framebuffers) in whichever context is
    current: after another scene's render that is the other scene's, whose objects of the same
    numbers it would delete. Its context current first, it frees its own."""
    context = getattr(renderer, "_gl_context", None)  # None where MUJOCO_GL makes no context
    if context is not None:
        context.make_current()
    renderer.close()


def set_lights(
    model: Any,
    lights: Sequence[int],
    rng: Any,
    *,
    centre: Sequence[float],
    fixed_offsets: Sequence[Sequence[float]],
    spread: float,
    heights: tuple[float, float],
    shadows: bool,
) -> None:
    """Set the scene lights ``lights`` (light ids of ``model``) and the ambient headlight.

    ``rng`` None: two fixed lights at ``centre + fixed_offsets``, aimed at ``centre``. Otherwise
    1 to ``len(lights)`` lights within ``spread`` (m) of the centre sideways and ``heights``
    above it, of random total intensity split among them, each tinted from white towards any
    hue, aimed within 0.3 m of the centre, over a random ambient level."""
    import numpy as np

    centre = np.asarray(centre, dtype=np.float64)
    if rng is None:
        count = len(fixed_offsets)
        positions = centre + np.asarray(fixed_offsets, dtype=np.float64)
        colours = np.asarray(FIXED_LIGHT_COLOURS[:count])
        ambient = FIXED_AMBIENT
    else:
        count = int(rng.integers(1, len(lights) + 1))
        positions = centre + np.column_stack(
            [
                rng.uniform(-spread, spread, count),
                rng.uniform(-spread, spread, count),
                rng.uniform(heights[0], heights[1], count),
            ]
        )
        intensity = rng.uniform(0.6, 1.6) * rng.dirichlet(np.ones(count))
        tint = 1.0 - 0.4 * rng.random((count, 3))
        colours = intensity[:, None] * tint / tint.max(axis=1, keepdims=True)
        ambient = rng.uniform(0.1, 0.35)
    model.vis.headlight.ambient[:] = ambient
    for i, light in enumerate(lights):
        on = i < count
        model.light_active[light] = on
        model.light_castshadow[light] = on and shadows
        if not on:
            continue
        aim = centre if rng is None else centre + np.append(rng.uniform(-0.3, 0.3, 2), 0.0)
        direction = aim - positions[i]
        model.light_pos[light] = positions[i]
        model.light_dir[light] = direction / np.linalg.norm(direction)
        model.light_diffuse[light] = colours[i]
        model.light_specular[light] = 0.3 * colours[i]
        model.light_ambient[light] = 0.0
