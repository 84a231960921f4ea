"""Structured, graded, layered hexahedral meshes of a pavement box.

Layout (a decision used by every kernel)
----------------------------------------
The mesh is a tensor product of three strictly increasing node-coordinate
arrays ``x`` (longitudinal, ``nnx`` nodes), ``y`` (lateral, ``nny``) and ``z``
(vertical, ``nnz``, ``z[0] = -depth`` at the bottom, ``z[-1] = 0`` at the
surface). Elements are axis-aligned bricks ``(i, j, k)`` spanning
``[x[i], x[i+1]] x [y[j], y[j+1]] x [z[k], z[k+1]]``; there are no connectivity
arrays. Nodal fields are stored component-major in C order with x fastest::

    u.shape == (3, nnz, nny, nnx)      # u[c, k, j, i], c = 0, 1, 2 for x, y, z

so a row of elements along x is contiguous (kernels vectorise across it).
Layer interfaces lie on element faces: ``slab_layer[k]`` is the index (into the
structure's layer list, top to bottom) of the material of element slab ``k``.

Grading: spacing follows ``h(s) = min(h_max, h_min + (g - 1) d(s))`` where
``d`` is the distance to the nearest fine region; this is the continuous form
of a geometric progression with ratio ``g`` (so neighbouring elements differ by
about a factor ``g`` at most). Compared with the paper's transitional elements
(Model 2, which refine locally under the contact area only), tensor-product
grading refines whole lines and planes, so it needs more elements for the same
smallest size, but every element stays an axis-aligned brick (no distorted
elements) and the kernels specialise to bricks (see :mod:`pavement.kernels`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["LayeredMesh", "graded_axis", "layered_mesh", "PRESETS", "preset_mesh"]

Interval = tuple[float, float]

#: growth ratio of the soil-extension slabs below the structure (see :func:`layered_mesh`)
EXTENSION_GROWTH = 1.6


def _size(s: NDArray, fine: Sequence[Interval], h_min: float, h_max: float, growth: float) -> NDArray:
    s = np.asarray(s, dtype=float)
    if not fine:
        return np.full_like(s, h_max)
    d = np.full_like(s, np.inf)
    for lo, hi in fine:
        d = np.minimum(d, np.maximum(0.0, np.maximum(lo - s, s - hi)))
    return np.minimum(h_max, h_min + (growth - 1.0) * d)


def tributary(d: NDArray) -> NDArray[np.float64]:
    """Nodal tributary lengths [m] of a 1-D grid with element sizes ``d`` [m], shape ``(d.size + 1,)``."""
    t = np.zeros(d.size + 1)
    t[:-1] += 0.5 * d
    t[1:] += 0.5 * d
    return t


def graded_axis(
    start: float,
    stop: float,
    h_min: float,
    h_max: float,
    growth: float = 1.2,
    fine: Sequence[Interval] = (),
    breakpoints: Sequence[float] = (),
) -> NDArray[np.float64]:
    """Graded 1-D node coordinates from ``start`` to ``stop`` [m].

    Parameters
    ----------
    start, stop : float
        Ends of the axis [m], ``start < stop``.
    h_min : float
        Element size inside the ``fine`` intervals [m].
    h_max : float
        Largest element size [m].
    growth : float
        Bounded growth ratio between neighbouring elements (>= 1).
    fine : sequence of (lo, hi)
        Intervals meshed at ``h_min``; empty means uniform ``h_max``.
    breakpoints : sequence of float
        Coordinates that must be nodes (layer interfaces).

    Returns
    -------
    ndarray (n,)
        Strictly increasing node coordinates including both ends.
    """
    if not stop > start:
        raise ValueError(f"axis needs start < stop, got start={float(start):g}, stop={float(stop):g}")
    if not (0 < h_min <= h_max):
        raise ValueError(f"element sizes need 0 < h_min <= h_max, got h_min={float(h_min):g}, h_max={float(h_max):g}")
    if growth < 1.0:
        raise ValueError(f"growth={float(growth):g} must be >= 1")
    pts = sorted({start, stop, *[b for b in breakpoints if start < b < stop]})
    nodes = [np.array([start])]
    for p, q in zip(pts[:-1], pts[1:]):
        s = np.linspace(p, q, 2001)
        inv = 1.0 / _size(s, fine, h_min, h_max, growth)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(s))])
        n = max(1, int(math.ceil(cum[-1] - 1e-9)))
        targets = np.linspace(0.0, cum[-1], n + 1)
        seg = np.interp(targets, cum, s)
        seg[0], seg[-1] = p, q
        nodes.append(seg[1:])
    out = np.concatenate(nodes)
    return np.ascontiguousarray(out)


@dataclass(frozen=True)
class LayeredMesh:
    """A structured brick mesh of a layered box; see the module docstring for the layout.

    Attributes
    ----------
    x, y, z : ndarray
        Node coordinates along each axis [m], strictly increasing; ``z[-1] = 0``.
    slab_layer : ndarray of int (nz,)
        Layer index (top-to-bottom order of the structure) of element slab ``k``.
    layer_names : tuple of str
        Names of the layers indexed by ``slab_layer``.
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    z: NDArray[np.float64]
    slab_layer: NDArray[np.int64]
    layer_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        for name in ("x", "y", "z"):
            a = getattr(self, name)
            if a.ndim != 1 or a.size < 2 or not np.all(np.diff(a) > 0):
                raise ValueError(f"mesh axis {name} must be a strictly increasing 1-D array of >= 2 nodes")
        if self.slab_layer.shape != (self.z.size - 1,):
            raise ValueError("slab_layer must have one entry per element slab (nnz - 1)")

    # sizes -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int, int]:
        """Element counts ``(nz, ny, nx)``."""
        return (self.z.size - 1, self.y.size - 1, self.x.size - 1)

    @property
    def node_shape(self) -> tuple[int, int, int]:
        """Node counts ``(nnz, nny, nnx)``."""
        return (self.z.size, self.y.size, self.x.size)

    @property
    def n_elements(self) -> int:
        nz, ny, nx = self.shape
        return nz * ny * nx

    @property
    def n_nodes(self) -> int:
        a, b, c = self.node_shape
        return a * b * c

    @property
    def dx(self) -> NDArray[np.float64]:
        return np.diff(self.x)

    @property
    def dy(self) -> NDArray[np.float64]:
        return np.diff(self.y)

    @property
    def dz(self) -> NDArray[np.float64]:
        return np.diff(self.z)

    @property
    def depth(self) -> float:
        return float(self.z[-1] - self.z[0])

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        return ((float(self.x[0]), float(self.x[-1])), (float(self.y[0]), float(self.y[-1])), (float(self.z[0]), float(self.z[-1])))

    def layer_top_z(self, layer: int) -> float:
        """z of the top face of the first slab of ``layer`` [m]."""
        ks = np.nonzero(self.slab_layer == layer)[0]
        if ks.size == 0:
            raise ValueError(f"layer {layer} is not in this mesh")
        return float(self.z[ks.max() + 1])

    def layer_bottom_z(self, layer: int) -> float:
        ks = np.nonzero(self.slab_layer == layer)[0]
        if ks.size == 0:
            raise ValueError(f"layer {layer} is not in this mesh")
        return float(self.z[ks.min()])

    def elements_per_layer(self) -> dict[str, int]:
        nz, ny, nx = self.shape
        out: dict[str, int] = {}
        for li in np.unique(self.slab_layer):
            name = self.layer_names[li] if li < len(self.layer_names) else f"layer{li}"
            out[name] = int(np.count_nonzero(self.slab_layer == li)) * ny * nx
        return out

    def smallest_element(self) -> tuple[float, float, float]:
        return (float(self.dx.min()), float(self.dy.min()), float(self.dz.min()))

    def summary_dict(self) -> dict:
        nz, ny, nx = self.shape
        return {
            "elements": self.n_elements,
            "nodes": self.n_nodes,
            "grid (nx, ny, nz)": (nx, ny, nz),
            "size [m]": (float(self.x[-1] - self.x[0]), float(self.y[-1] - self.y[0]), self.depth),
            "smallest element [m]": self.smallest_element(),
            "largest element [m]": (float(self.dx.max()), float(self.dy.max()), float(self.dz.max())),
            "elements per layer": self.elements_per_layer(),
        }


def layered_mesh(
    length: float | Interval,
    width: float | Interval,
    thicknesses: Sequence[float],
    layer_names: Sequence[str] = (),
    *,
    h_fine: float = 0.05,
    h_fine_y: float | None = None,
    h_max: float = 0.5,
    h_surface: float | None = None,
    h_max_z: float | None = None,
    growth: float = 1.2,
    fine_x: Sequence[Interval] | None = None,
    fine_y: Sequence[Interval] | None = None,
    extension_from: float | None = None,
    extension_growth: float = EXTENSION_GROWTH,
) -> LayeredMesh:
    """Mesh a layered box.

    Parameters
    ----------
    length, width : float or (lo, hi)
        Extent along x and y [m]; a float ``L`` means ``(0, L)`` for x and
        ``(-W/2, W/2)`` for y (centred on the vehicle's centreline).
    thicknesses : sequence of float
        Layer thicknesses from the top [m]; the box depth is their sum.
    layer_names : sequence of str
        Names, same length as ``thicknesses``.
    h_fine : float
        In-plane element size in the fine regions [m].
    h_fine_y : float, optional
        Lateral size in the fine regions [m] (default ``h_fine``).
    h_max : float
        Largest in-plane element size [m].
    h_surface : float, optional
        Vertical element size at the surface [m] (default ``h_fine``).
    h_max_z : float, optional
        Largest vertical size [m] (default ``h_max``).
    growth : float
        Bounded growth ratio between neighbouring elements.
    fine_x, fine_y : sequence of (lo, hi), optional
        Fine intervals along x and y (default: the whole axis is fine along x,
        none along y).
    extension_from : float, optional
        Depth [m] below which the box is a soil extension (the far-field models: natural soil
        between the structure and the infinite elements): its slabs grow geometrically from the
        slab above by ``extension_growth`` (no ``h_max_z`` cap), the fewest that fill it.
    extension_growth : float
        Growth ratio of the extension slabs (> 1).

    Returns
    -------
    LayeredMesh
    """
    if not thicknesses:
        raise ValueError("thicknesses must list at least one layer")
    for i, t in enumerate(thicknesses):
        if not (t > 0 and math.isfinite(t)):
            raise ValueError(f"thicknesses[{i}]={float(t):g} must be > 0 m")
    xr = (0.0, float(length)) if np.isscalar(length) else (float(length[0]), float(length[1]))
    yr = (-0.5 * float(width), 0.5 * float(width)) if np.isscalar(width) else (float(width[0]), float(width[1]))
    depth = float(sum(thicknesses))
    fx = [xr] if fine_x is None else list(fine_x)
    fy = [] if fine_y is None else list(fine_y)
    x = graded_axis(*xr, h_fine, h_max, growth, fx)
    y = graded_axis(*yr, h_fine if h_fine_y is None else h_fine_y, h_max, growth, fy)
    hs = h_fine if h_surface is None else h_surface
    hz = h_max if h_max_z is None else h_max_z
    interfaces = list(-np.cumsum(thicknesses)[:-1])
    if extension_from is not None and 0.0 < extension_from < depth - 1e-9:
        if not extension_growth > 1.0:
            raise ValueError(f"extension_growth={extension_growth!r} must be > 1")
        top = graded_axis(-float(extension_from), 0.0, hs, hz, growth, [(0.0, 0.0)],
                          [b for b in interfaces if b > -extension_from + 1e-9])
        ext = depth - float(extension_from)
        h0 = float(top[1] - top[0])
        # the most slabs whose geometric sizes (h0 g, h0 g^2, ...) still fit, stretched to fill exactly
        n, total = 1, h0 * extension_growth
        while total + h0 * extension_growth ** (n + 1) <= ext * (1 + 1e-9):
            n += 1
            total += h0 * extension_growth**n
        h = h0 * extension_growth ** np.arange(1, n + 1) * (ext / total)
        z = np.concatenate([-float(extension_from) - np.cumsum(h)[::-1], top])
        z[0] = -depth
    else:
        z = graded_axis(-depth, 0.0, hs, hz, growth, [(0.0, 0.0)], interfaces)
    zc = 0.5 * (z[1:] + z[:-1])
    tops = np.concatenate([[0.0], -np.cumsum(thicknesses)])
    slab_layer = np.searchsorted(-tops, -zc) - 1
    slab_layer = np.clip(slab_layer, 0, len(thicknesses) - 1).astype(np.int64)
    names = tuple(layer_names) if layer_names else tuple(f"layer{i}" for i in range(len(thicknesses)))
    return LayeredMesh(x=x, y=y, z=z, slab_layer=slab_layer, layer_names=names)


# Wheel-path lateral extent of the EQ1168G1 preset (tyre centres within about
# +-1.15 m of the centreline, plus half a tyre width and a margin).
_WHEEL_BAND = (-1.35, 1.35)
_TABLE1 = (0.15, 0.34, 0.20, 2.00)
_TABLE1_NAMES = ("asphalt", "base", "subbase", "subgrade")

PRESETS: dict[str, dict] = {
    # Tiny meshes for tests and examples.
    "tiny": dict(length=4.0, width=3.0, thicknesses=_TABLE1, h_fine=0.25, h_max=0.6, growth=1.5),
    "small": dict(length=8.0, width=4.0, thicknesses=_TABLE1, h_fine=0.1, h_max=0.6, growth=1.3, fine_y=[_WHEEL_BAND]),
    # Coupled demo: finishes in a few minutes on 2 cores. 8 m wide: with the far field the whole truck at rest
    # is within 4-6 % of the layered half-space (4 m: 28-36 % stiff; see the README, far field).
    "demo": dict(length=16.0, width=8.0, thicknesses=_TABLE1, h_fine=0.1, h_max=0.8, h_surface=0.05, growth=1.3, fine_y=[_WHEEL_BAND]),
    # Paper Table 2, Model 1 (static, 15 m x 10 m x 2.69 m, about 60 000 elements), fine under the parked truck.
    "model1": dict(length=(-5.0, 10.0), width=10.0, thicknesses=_TABLE1, h_fine=0.045, h_max=1.0, h_surface=0.05, growth=1.3,
                   fine_x=[(-0.4, 0.4), (5.2, 6.0)], fine_y=[(-1.3, -0.6), (0.6, 1.3)]),
    # Model 2 (80 m x 5 m, about 1.0e6 elements), dense along the wheel paths.
    "model2": dict(length=80.0, width=5.0, thicknesses=_TABLE1, h_fine=0.05, h_max=0.8, h_surface=0.04, growth=1.3,
                   fine_y=[(-1.3, -0.6), (0.6, 1.3)]),
    # Model 3 (200 m x 10 m), about 644 000 elements.
    "model3": dict(length=200.0, width=10.0, thicknesses=_TABLE1, h_fine=0.1, h_fine_y=0.25, h_max=1.0, h_surface=0.04,
                   h_max_z=0.5, growth=1.25, fine_y=[(-1.3, 1.3)]),
}


def preset_mesh(name: str, **overrides) -> LayeredMesh:
    """Mesh of a named preset, with keyword overrides of :data:`PRESETS` (``layered_mesh`` arguments).

    =========  ====================  ==========  ===================================================
    preset     L x W x D [m]         elements    use
    =========  ====================  ==========  ===================================================
    ``tiny``   4 x 3 x 2.69          560         unit tests; shorter than the EQ1168G1's 5.6 m wheelbase
    ``small``  8 x 4 x 2.69          25 200      quick coupled runs (the truck fits for ~2 m of travel)
    ``demo``   16 x 8 x 2.69         80 640      ``cosim demo`` (0.55 s at 60 km/h)
    ``model1`` 15 x 10 x 2.69        59 904      the paper's static Model 1 (truck parked at x = 0..5.6 m)
    ``model2`` 80 x 5 x 2.69         1 017 600   the paper's Model 2
    ``model3`` 200 x 10 x 2.69       644 000     the paper's Model 3 (11.6 s at 60 km/h fit)
    =========  ====================  ==========  ===================================================

    ``cosim presets [--speed-kmh V]`` lists them with the longest run of the default truck
    (:func:`cosim.placement.preset_table`).
    """
    if name not in PRESETS:
        raise ValueError(f"mesh preset {name!r} unknown; choose one of {sorted(PRESETS)}")
    kw = dict(PRESETS[name])
    kw.setdefault("layer_names", _TABLE1_NAMES)
    kw.update(overrides)
    return layered_mesh(**kw)
