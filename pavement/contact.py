"""Tyre-patch load spreading and surface sampling on the top face of the brick mesh.

One weight matrix ``P`` (n_patches x surface nodes) does both jobs, so loading
and sampling are exactly transposed (the coupling's energy exchange is
consistent)::

    P[p, node] = integral_patch q_p(x, y) N_node(x, y) dA  /  integral_patch q_p dA
    spread:  f_node += F_p * P[p, node]        (F_p: force ON the pavement, negative = down; the
                                                same weights spread a tangential traction)
    sample:  s_p     = sum_node P[p, node] * field[node]   (pressure-weighted mean under patch p)

``N_node`` are the bilinear shape functions of the top faces of the bricks
(the trace of the trilinear brick), ``q_p`` the pressure profile.

Workflow::

    >>> import numpy as np
    >>> from pavement.mesh import preset_mesh
    >>> mesh = preset_mesh("tiny")
    >>> sc = SurfaceContact(mesh)
    >>> patches = Patches([1.0, 2.1], [0.3, -0.2], 0.2, 0.15, shape="ellipse", profile="bowl")
    >>> w = sc.weights(patches)                      # once per step
    >>> f = np.zeros(mesh.node_shape[1:])
    >>> sc.spread(w, np.array([-20e3, -25e3]), f)    # nodal vertical forces [N]
    >>> bool(abs(f.sum() + 45e3) < 1e-8)
    True
    >>> uz = np.zeros(mesh.node_shape[1:])
    >>> sc.sample(w, uz).shape                       # mean deflection under each patch [m]
    (2,)

Patches
-------
A patch has a centre ``(x, y)`` [m], a ``length`` along x and a ``width``
along y [m], a ``shape`` (``"rectangle"`` or ``"ellipse"`` with those axes)
and a pressure ``profile``:

``"uniform"``
    ``q = 1``.
``"bowl"``
    The upside-down bowl of the paper's Fig. 9: about 0.7 MPa over most of the
    patch and 2 MPa at the centre, at 0.7 MPa inflation and the same total force.
    With ``u, v`` the coordinates normalised by the half axes (``|u|, |v| <= 1``)
    and ``rho^2 = u^2 + v^2``, a plateau plus a compact central dome::

        q(u, v) = c0 + c1 (1 - rho^2 / r0^2)^2   for rho < r0,     c0 elsewhere on the patch

    with ``c0 + c1 = BOWL_PEAK_RATIO = 2 / 0.7`` (centre / mean pressure) and
    ``c0 = 1 - c1 d`` (``d = (pi r0^2 / 3) / area of the unit patch``, the mean of
    the dome), so the mean of ``q`` over the patch is exactly 1 and the patch
    force is the mean (inflation) pressure times the area. With ``r0 =
    BOWL_RADIUS = 0.25`` and 0.7 MPa: centre 2.0 MPa, plateau 0.678 MPa
    (rectangle) / 0.672 MPa (ellipse). :func:`bowl_profile` is the one definition
    (also :func:`cosim.tyre.bowl_shape` and :meth:`cosim.tyre.PatchModel.pressure`);
    of the shapes tried it matches Fig. 9 best (a Gaussian bowl with the same
    mean and a centre/edge ratio of 2/0.7 gave only 0.60 / 1.71 MPa).

Patches may sit anywhere and move every step; they may cover elements
partly. A patch reaching beyond the mesh surface raises ``ValueError`` unless
``outside="clip"``: then the part outside is dropped (its share of the force
is carried by whatever lies outside, e.g. the rigid approach road) and the
weights of the patch sum to its ``coverage`` < 1, not renormalised.

Integration
-----------
On each element the shape functions are linear in x and in y. Hence:

* the plateau of rectangles (uniform rectangles entirely) is integrated
  **exactly** (to rounding): the weights are outer products of 1-D integrals
  of the hat functions, element by element;
* ellipses, and the bowl's dome (an ellipse of semi-axes ``r0 L/2, r0 W/2``
  with the polynomial ``(1 - rho^2)^2``): the outer variable is ``phi`` with ``y = y_c + (W/2) sin(phi)``
  (chord ``x_c +- (L/2) cos(phi)``; this removes the
  square-root ends), integrated by Gauss-Legendre (``n_gauss`` points, default
  4) on cells split at the y mesh lines and their mirrors about the centre, at
  the crossings of the boundary with the x mesh lines, and into at least
  ``ELLIPSE_CELLS`` (patch ellipse) or ``BOWL_CELLS`` (dome) equal parts; each
  chord is integrated exactly (a polynomial along it). The integrand is smooth on every
  cell, so the weights converge spectrally: the default differs from a
  16-point rule by at most ~1e-7 of the largest weight for ellipses (measured
  max 1.1e-7; ``tests/test_contact.py`` checks 2e-6) and ~4e-10 for bowl
  rectangles (checks 2e-9).

In every case the force and the first moments are exact to rounding:
``sum_node P = 1`` (partition of unity, the same integral normalises) and
``sum_node P x_node = x_c`` (bilinear shape functions reproduce linear fields,
and the ellipse rule is symmetric about the centre). Cost per step on this
machine: about 1.5-2 us per rectangle, 6 us per uniform ellipse and 20 us per
bowl ellipse (0.1 m elements, 0.05-0.5 m patches).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pavement.kernels_contact import (
    BOWL_CELLS,
    ELLIPSE_CELLS,
    GL_W,
    GL_X,
    sample_kernel,
    spread_kernel,
    weights_kernel,
)
from pavement.mesh import LayeredMesh

__all__ = [
    "BOWL_PEAK_RATIO",
    "BOWL_RADIUS",
    "PROFILES",
    "SHAPES",
    "PatchWeights",
    "Patches",
    "SurfaceContact",
    "bowl_parameters",
    "bowl_profile",
    "patch_weights",
    "pressure_profile",
    "sample",
    "spread",
]

SHAPES = ("rectangle", "ellipse")
PROFILES = ("uniform", "bowl")
#: centre / mean pressure of the bowl profile (paper Fig. 9: 2 MPa at 0.7 MPa inflation)
BOWL_PEAK_RATIO = 2.0 / 0.7
#: radius of the bowl's central dome, in units of the patch half axes
BOWL_RADIUS = 0.25


# --------------------------------------------------------------------------------------------------
# patches and profile
# --------------------------------------------------------------------------------------------------
def _codes(value, names: Sequence[str], field: str, n: int) -> NDArray[np.int64]:
    if isinstance(value, str):
        value = [value] * n
    value = list(value)
    if len(value) != n:
        raise ValueError(f"{field} has {len(value)} entries, expected {n} (one per patch) or a single name")
    out = np.empty(n, dtype=np.int64)
    for i, v in enumerate(value):
        if v not in names:
            raise ValueError(f"{field}[{i}]={v!r} unknown; choose one of {names}")
        out[i] = names.index(v)
    return out


@dataclass(frozen=True, init=False)
class Patches:
    """Contact patches, arrays of shape ``(n,)``.

    Parameters
    ----------
    x, y : array_like
        Patch centres [m].
    length, width : array_like or float
        Extent along x and along y [m], > 0 (axes of the ellipse).
    shape : str or sequence of str
        ``"rectangle"`` or ``"ellipse"`` (per patch or for all).
    profile : str or sequence of str
        ``"uniform"`` or ``"bowl"`` (see the module docstring).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    length: NDArray[np.float64]
    width: NDArray[np.float64]
    shape: NDArray[np.int64]
    profile: NDArray[np.int64]

    def __init__(self, x, y, length, width, shape="rectangle", profile="uniform") -> None:
        x = np.atleast_1d(np.asarray(x, dtype=float)).ravel()
        n = x.size
        vals = {"x": x}
        for name, v in (("y", y), ("length", length), ("width", width)):
            a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
            if a.size == 1 and n != 1:
                a = np.full(n, a[0])
            if a.size != n:
                raise ValueError(f"patch {name} has {a.size} entries, expected {n}")
            vals[name] = a
        for name in ("x", "y"):
            if not np.all(np.isfinite(vals[name])):
                raise ValueError(f"patch {name}={vals[name]!r} must be finite")
        for name in ("length", "width"):
            bad = ~(np.isfinite(vals[name]) & (vals[name] > 0))
            if bad.any():
                raise ValueError(f"patch {name}[{int(np.argmax(bad))}]={vals[name][bad][0]!r} must be > 0 m")
        for name, a in vals.items():
            object.__setattr__(self, name, np.ascontiguousarray(a))
        object.__setattr__(self, "shape", _codes(shape, SHAPES, "shape", n))
        object.__setattr__(self, "profile", _codes(profile, PROFILES, "profile", n))

    def __len__(self) -> int:
        return self.x.size

    @property
    def area(self) -> NDArray[np.float64]:
        """Patch areas [m^2]."""
        a = self.length * self.width
        return np.where(self.shape == 1, 0.25 * math.pi * a, a)


def bowl_parameters(shape: str, peak_ratio: float = BOWL_PEAK_RATIO, radius: float = BOWL_RADIUS
                    ) -> tuple[float, float, float]:
    """``(c0, c1, r0)`` of the bowl ``q = c0 + c1 (1 - rho^2/r0^2)^2`` (``rho < r0``) on ``shape``.

    Parameters
    ----------
    shape : {"rectangle", "ellipse"}
        Unit patch ``[-1, 1]^2`` (area 4) or the unit disc (area pi).
    peak_ratio : float
        Centre / mean pressure ``c0 + c1``, >= 1 [-].
    radius : float
        Dome radius ``r0`` in units of the half axes, ``0 < r0 <= 1``.

    Returns
    -------
    c0, c1, r0 : float
        Plateau and dome amplitude (mean of ``q`` over the patch exactly 1) and ``r0``.
    """
    if shape not in SHAPES:
        raise ValueError(f"shape={shape!r} must be one of {SHAPES}")
    if not (1.0 <= peak_ratio < math.inf):
        raise ValueError(f"peak_ratio={peak_ratio!r} must be >= 1")
    if not (0.0 < radius <= 1.0):
        raise ValueError(f"radius={radius!r} must be in (0, 1]")
    dome_mean = (math.pi * radius**2 / 3.0) / (4.0 if shape == "rectangle" else math.pi)
    c1 = (peak_ratio - 1.0) / (1.0 - dome_mean)
    c0 = 1.0 - c1 * dome_mean
    return c0, c1, float(radius)


def bowl_profile(u: NDArray, v: NDArray, shape: str = "ellipse", peak_ratio: float = BOWL_PEAK_RATIO,
                 radius: float = BOWL_RADIUS) -> NDArray[np.float64]:
    """The bowl profile (module docstring): dimensionless pressure, mean 1 over the unit patch.

    Parameters
    ----------
    u, v : array_like
        Coordinates normalised by the half length / half width (broadcast together).
    shape : {"rectangle", "ellipse"}
    peak_ratio, radius : float
        See :func:`bowl_parameters`.

    Returns
    -------
    ndarray
        ``c0 + c1 (1 - rho^2/r0^2)^2`` inside the dome, ``c0`` elsewhere on the patch, 0 outside;
        times the mean pressure ``F / area`` [Pa] it is the contact pressure.
    """
    c0, c1, r0 = bowl_parameters(shape, peak_ratio, radius)
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    r2 = u * u + v * v
    d = np.clip(1.0 - r2 / r0**2, 0.0, None)
    q = c0 + c1 * d * d
    inside = (r2 <= 1.0) if shape == "ellipse" else (np.abs(u) <= 1.0) & (np.abs(v) <= 1.0)
    return np.where(inside, q, 0.0)


def pressure_profile(u: NDArray, v: NDArray, shape: str = "ellipse", profile: str = "bowl", *,
                     peak_ratio: float = BOWL_PEAK_RATIO, radius: float = BOWL_RADIUS) -> NDArray[np.float64]:
    """Normalised pressure ``q(u, v)`` (mean 1 over the unit patch), zero outside the shape.

    Parameters
    ----------
    u, v : array_like
        Coordinates normalised by the half length / half width (patch = ``|u|, |v| <= 1``,
        ellipse ``u^2 + v^2 <= 1``).
    shape, profile : str
        As in :class:`Patches`.
    peak_ratio, radius : float
        Bowl parameters (:func:`bowl_parameters`).

    Returns
    -------
    ndarray
        ``q``; multiply by the mean pressure ``F / area`` [Pa] for the contact pressure.
    """
    if profile not in PROFILES:
        raise ValueError(f"profile={profile!r} must be one of {PROFILES}")
    if shape not in SHAPES:
        raise ValueError(f"shape={shape!r} must be one of {SHAPES}")
    if profile == "bowl":
        return bowl_profile(u, v, shape, peak_ratio, radius)
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    r2 = u * u + v * v
    inside = (r2 <= 1.0) if shape == "ellipse" else (np.abs(u) <= 1.0) & (np.abs(v) <= 1.0)
    return np.where(inside, 1.0, 0.0)


# --------------------------------------------------------------------------------------------------
# drivers
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PatchWeights:
    """Compact weights of :func:`patch_weights`: per patch a dense block over a node range.

    Patch ``p`` touches surface nodes ``j in [iy0, iy0 + ny)``, ``i in [ix0, ix0 + nx)``; its
    weights are ``w[offset[p]:offset[p+1]].reshape(ny, nx)``. ``coverage[p]`` is the sum of its
    weights (1 inside the mesh, less when clipped).
    """

    ix0: NDArray[np.int64]
    iy0: NDArray[np.int64]
    nx: NDArray[np.int64]
    ny: NDArray[np.int64]
    offset: NDArray[np.int64]
    w: NDArray[np.float64]
    coverage: NDArray[np.float64]
    surface_shape: tuple[int, int]

    def __len__(self) -> int:
        return self.ix0.size

    def block(self, p: int) -> NDArray[np.float64]:
        """Weights of patch ``p`` as ``(ny, nx)``."""
        return self.w[self.offset[p]: self.offset[p + 1]].reshape(self.ny[p], self.nx[p])

    def dense(self) -> NDArray[np.float64]:
        """The full matrix as ``(n, nny, nnx)`` (for tests and plots)."""
        out = np.zeros((len(self),) + tuple(self.surface_shape))
        for p in range(len(self)):
            out[p, self.iy0[p]: self.iy0[p] + self.ny[p], self.ix0[p]: self.ix0[p] + self.nx[p]] = self.block(p)
        return out

    def as_matrix(self):
        """``P`` as a scipy CSR matrix ``(n, nny * nnx)`` (surface nodes x fastest)."""
        import scipy.sparse as sp

        nny, nnx = self.surface_shape
        rows, cols, vals = [], [], []
        for p in range(len(self)):
            jj, ii = np.meshgrid(np.arange(self.ny[p]) + self.iy0[p], np.arange(self.nx[p]) + self.ix0[p], indexing="ij")
            rows.append(np.full(jj.size, p))
            cols.append((jj * nnx + ii).ravel())
            vals.append(self.block(p).ravel())
        if not rows:
            return sp.csr_matrix((0, nny * nnx))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(len(self), nny * nnx))


def patch_weights(
    mesh: LayeredMesh,
    patches: Patches,
    *,
    n_gauss: int | None = None,
    outside: str = "error",
    peak_ratio: float = BOWL_PEAK_RATIO,
    radius: float = BOWL_RADIUS,
) -> PatchWeights:
    """Consistent surface weights ``P`` of the patches (see the module docstring).

    Parameters
    ----------
    mesh : LayeredMesh
    patches : Patches
    n_gauss : int, optional
        Gauss points per cell and direction (1..16). Default: 1 for uniform rectangles (exact),
        4 otherwise.
    outside : {"error", "clip"}
        What to do with patches that reach beyond the mesh surface.
    peak_ratio, radius : float
        Bowl profile parameters (see :func:`bowl_parameters`).

    Returns
    -------
    PatchWeights
    """
    if outside not in ("error", "clip"):
        raise ValueError(f"outside={outside!r} must be 'error' or 'clip'")
    n = len(patches)
    if n_gauss is not None and not (1 <= int(n_gauss) <= 16):
        raise ValueError(f"n_gauss={n_gauss!r} must be in 1..16")
    ng = np.empty(n, dtype=np.int64)
    for p in range(n):
        if n_gauss is not None:
            ng[p] = int(n_gauss)
        else:
            ng[p] = 4
    b0 = np.ones(n)
    b1 = np.zeros(n)
    br = np.ones(n)
    for code, name in enumerate(SHAPES):
        sel = (patches.profile == 1) & (patches.shape == code)
        if sel.any():
            b0[sel], b1[sel], br[sel] = bowl_parameters(name, peak_ratio, radius)
    status, ix0, iy0, nxs, nys, offset, w, cov = weights_kernel(
        (mesh.x, mesh.y), (patches.x, patches.y, patches.length, patches.width),
        (patches.shape, patches.profile, b0, b1, br, ng), (ELLIPSE_CELLS, BOWL_CELLS, GL_X, GL_W),
        1 if outside == "clip" else 0,
    )
    if outside == "error" and status.any():
        p = int(np.argmax(status))
        (x0, x1), (y0, y1), _ = mesh.bounds
        raise ValueError(
            f"patch {p} (centre x={patches.x[p]:.4g}, y={patches.y[p]:.4g} m, length {patches.length[p]:.4g}, "
            f"width {patches.width[p]:.4g} m) reaches beyond the mesh surface x in [{x0:.4g}, {x1:.4g}], "
            f"y in [{y0:.4g}, {y1:.4g}] m; move it or pass outside='clip'"
        )
    return PatchWeights(ix0, iy0, nxs, nys, offset, w, cov, (mesh.y.size, mesh.x.size))


def spread(weights: PatchWeights, forces: NDArray, out: NDArray) -> None:
    """Add the consistent nodal forces of the patches to ``out`` (nny, nnx) [N], one component.

    The same weights serve every component: the vertical force (``f_surface``) and a tangential
    traction with the patch's pressure profile (``f_surface_xy[0]``, tyre shear), so the nodal
    forces have the patch force as resultant and no moment about the patch centre.

    Parameters
    ----------
    weights : PatchWeights
    forces : ndarray (n,)
        Total force of each patch ON THE PAVEMENT along the component [N] (vertical: negative =
        downward; longitudinal: positive = +x).
    out : ndarray (nny, nnx)
        Surface nodal force array, accumulated in place (e.g. ``f_ext[2, -1]``).
    """
    F = np.asarray(forces, dtype=float)
    if F.shape != (len(weights),):
        raise ValueError(f"forces has shape {F.shape}, expected ({len(weights)},)")
    if out.shape != tuple(weights.surface_shape):
        raise ValueError(f"out has shape {out.shape}, expected surface shape {weights.surface_shape}")
    spread_kernel(weights.ix0, weights.iy0, weights.nx, weights.ny, weights.offset, weights.w, F, out)


def sample(weights: PatchWeights, field: NDArray, out: NDArray | None = None) -> NDArray[np.float64]:
    """Pressure-weighted mean of a surface nodal field under each patch, ``P @ field``.

    Parameters
    ----------
    weights : PatchWeights
    field : ndarray (nny, nnx)
        E.g. ``u[2, -1]`` (vertical surface displacement [m]) or the velocity.
    out : ndarray (n,), optional

    Returns
    -------
    ndarray (n,)
        For clipped patches the sum covers only the part on the mesh (weights sum to ``coverage``).
    """
    if field.shape != tuple(weights.surface_shape):
        raise ValueError(f"field has shape {field.shape}, expected surface shape {weights.surface_shape}")
    if out is None:
        out = np.empty(len(weights))
    sample_kernel(weights.ix0, weights.iy0, weights.nx, weights.ny, weights.offset, weights.w, field, out)
    return out


class SurfaceContact:
    """Load/sample operators of a mesh's top surface (thin convenience wrapper).

    Parameters
    ----------
    mesh : LayeredMesh
    outside : {"error", "clip"}
        Policy for patches beyond the mesh (see :func:`patch_weights`).
    n_gauss : int, optional
        Gauss points per cell (see :func:`patch_weights`).
    bowl_peak_ratio, bowl_radius : float
        Bowl profile parameters (see :func:`bowl_parameters`).
    """

    def __init__(self, mesh: LayeredMesh, *, outside: str = "error", n_gauss: int | None = None,
                 bowl_peak_ratio: float = BOWL_PEAK_RATIO, bowl_radius: float = BOWL_RADIUS) -> None:
        self.mesh = mesh
        self.outside = outside
        self.n_gauss = n_gauss
        self.bowl_peak_ratio = float(bowl_peak_ratio)
        self.bowl_radius = float(bowl_radius)

    def weights(self, patches: Patches) -> PatchWeights:
        """Weights of ``patches`` (compute once per step, use for both spread and sample)."""
        return patch_weights(self.mesh, patches, n_gauss=self.n_gauss, outside=self.outside,
                             peak_ratio=self.bowl_peak_ratio, radius=self.bowl_radius)

    def spread(self, weights: PatchWeights, forces: NDArray, out: NDArray) -> None:
        """See :func:`spread`."""
        spread(weights, forces, out)

    def sample(self, weights: PatchWeights, field: NDArray, out: NDArray | None = None) -> NDArray[np.float64]:
        """See :func:`sample`."""
        return sample(weights, field, out)
