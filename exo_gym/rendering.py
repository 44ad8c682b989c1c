"""Pictures of a walking trial: a stick figure of the biped's scored step on its slope (the env's
``render``), drawn off-screen with Matplotlib's Agg canvas (imported only when a frame is drawn)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .dynamics import points
from .model import BipedParams

__all__ = ["stick_figure"]


def stick_figure(params: BipedParams, qs: NDArray[np.float64], phases: NDArray[np.float64], width: int = 480,
                 height: int = 320) -> NDArray[np.uint8]:
    """An RGB image (height, width, 3) of up to six configurations of one step, lighter to darker in time.

    :param params: the biped (its slope and leg length set the view)
    :param qs: (n, 8) configurations of the step, n >= 1
    :param phases: (n,) their contact phases (2: toe phase, whose coordinates have the toe at the origin)
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / 80, height / 80), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    s = params.slope
    toe = -params.lf * np.array([np.cos(s), np.sin(s)])
    chain = [0, 1, 2, 3, 4, 5, 6]
    for i in np.linspace(0, len(qs) - 1, min(6, len(qs))).astype(int):
        pts = points(qs[i], params.pack())
        if int(phases[i]) == 2:
            pts = pts + toe  # toe-phase coordinates have the toe at the origin
        shade = 0.2 + 0.8 * i / max(1, len(qs) - 1)
        ax.plot(pts[chain, 0], pts[chain, 1], "-o", color=(0.1, 0.3 * shade, shade), ms=3, lw=2)
        ax.plot(pts[[0, 7], 0], pts[[0, 7], 1], "-", color=(0.1, 0.3 * shade, shade), lw=2)
    span = 1.2 * params.leg_length
    xs = np.array([-span, span])
    ax.plot(xs, np.tan(s) * xs, "k-", lw=1)
    ax.set_xlim(-span, span)
    ax.set_ylim(-0.3 * span, 1.1 * span)
    ax.set_aspect("equal")
    ax.set_axis_off()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    return np.ascontiguousarray(img, dtype=np.uint8)
