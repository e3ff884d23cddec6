"""Compiled kernels of the model: the one place for numba code.

Each kernel is a small ``@numba.njit`` function over scalars and tiny arrays, named after the
equation it computes and mirroring a NumPy function of :mod:`mcdpr_gym.model`, which stays the
reference (the oracle of ``tests/model/test_kernels.py``). Units are those of the reference:
metres, radians, newtons. The kernels work on one state at a time; the ``*_batch`` drivers at
the end loop over states and are what :class:`planners.validity.Checker` and
:mod:`planners.ee_search` call.

Compilation is lazy (on a kernel's first call, not at ``import mcdpr_gym``, which never imports
this module) and cached on disk (``cache=True``). The cache sits in ``__pycache__`` beside this
file; when that folder is not writable (a read-only install) and ``NUMBA_CACHE_DIR`` is not set,
it goes to ``$XDG_CACHE_HOME/mcdpr-gym/numba`` (default ``~/.cache/mcdpr-gym/numba``). This only
takes effect when numba is first imported here; set ``NUMBA_CACHE_DIR`` yourself otherwise.

``MCDPR_KERNELS=numpy`` makes every caller use the NumPy reference instead (:func:`enabled`).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path


def _cache_dir_writable(folder: Path) -> bool:
    target = folder / "__pycache__"
    probe = target if target.exists() else folder
    return os.access(probe, os.W_OK)


def _set_cache_dir() -> None:
    """Point ``NUMBA_CACHE_DIR`` at a user cache folder when the package folder is read-only."""
    if "NUMBA_CACHE_DIR" in os.environ or _cache_dir_writable(Path(__file__).parent):
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    os.environ["NUMBA_CACHE_DIR"] = str(base / "mcdpr-gym" / "numba")


_set_cache_dir()

# Every module of compiled kernels (paths from the installed packages' root). numba checks a
# cached function against its own module's source only: a kernel that calls one of another
# module keeps the callee's old code, inlined, after that module changes. So the caches of all
# of them are dropped together whenever any of their sources changes (:func:`refresh_caches`).
_ROOT = Path(__file__).resolve().parents[2]
KERNEL_SOURCES = tuple(_ROOT / f for f in (
    "mcdpr_gym/model/kernels.py", "mcdpr_gym/model/statics_kernels.py",
    "mcdpr_gym/envs/step_kernels.py", "mcdpr_gym/sim/force_kernels.py",
    "planners/rrt_kernels.py"))
STAMP = "mcdpr-kernel-sources.sha256"


def _cache_folder(py_file: Path, cache_dir: str) -> Path:
    """Where numba caches the functions of ``py_file`` (numba.core.caching's locators:
    ``NUMBA_CACHE_DIR`` when set, else ``__pycache__`` beside the file)."""
    if cache_dir:
        sub = py_file.parent
        return Path(cache_dir) / f"{sub.name}_{hashlib.sha1(str(sub).encode()).hexdigest()}"
    return py_file.parent / "__pycache__"


def refresh_caches(sources: tuple[Path, ...] = KERNEL_SOURCES) -> bool:
    """Delete numba's cached kernels of every module in ``sources`` when the digest of their
    sources differs from the one recorded at the last refresh (then record it); True when it
    deleted. Runs at the import of this module, before any kernel is loaded. Best effort: a
    folder that cannot be written is left as it is (numba cannot cache there either)."""
    present = [f for f in sources if f.is_file()]
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in present)).hexdigest()
    cache_dir = os.environ.get("NUMBA_CACHE_DIR", "")
    stamp = _cache_folder(present[0], cache_dir) / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for f in present:
            for old in _cache_folder(f, cache_dir).glob(f"{f.stem}.*.nb[ci]"):
                old.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_name(f"{STAMP}.{os.getpid()}.tmp")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        return False
    return True


refresh_caches()

import numba  # noqa: E402  (after the cache location is settled)
import numpy as np  # noqa: E402

_jit = numba.njit(cache=True, error_model="numpy")

TINY_SQUARED = 1e-300  # as mcdpr_gym.model.collision._TINY_SQUARED [m²]
NEWTON_ITERS = 12  # as mcdpr_gym.model.collision._NEWTON_ITERS
PAIRS = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)], dtype=np.int64)
MAX_VERTS = 16  # room for a feasible tension polygon (at most 7 vertices)


def enabled() -> bool:
    """Whether callers use the kernels: not when ``MCDPR_KERNELS=numpy`` (read at each call)."""
    return os.environ.get("MCDPR_KERNELS", "numba").strip().lower() != "numpy"


def arg(a: object) -> np.ndarray:
    """``a`` as a writable, C-contiguous float64 array (copied only when it is not one): the
    one array type the kernels are compiled and cached for. A read-only array (a scenario's
    obstacles, a broadcast view) would make numba load or compile a second specialisation at the
    first call, inside a plan's time."""
    return np.require(a, dtype=float, requirements=("C", "W"))


# ---------------------------------------------------------------------------------------------
# Cable state (eq. 1) and the kinematic index (eq. 8–11)
# ---------------------------------------------------------------------------------------------


@_jit
def cable_state_eq1(bases, P, heights, anchors, a, l, length, u):
    """Eq. 1: exit points ``a_ij``, cables ``l_ij = a_ij − (P + b_ij)``, ``‖l_ij‖``, ``u_ij``.

    ``bases (4, ≥2)``, ``P (3,)``, ``heights (8,)``, ``anchors (8, 3)`` [m]; writes ``a, l, u
    (8, 3)`` and ``length (8,)`` (:func:`mcdpr_gym.model.indices.cable_state`). A zero-length
    cable gets a zero unit vector.
    """
    for c in range(8):
        a[c, 0] = bases[c // 2, 0]
        a[c, 1] = bases[c // 2, 1]
        a[c, 2] = heights[c]
        for k in range(3):
            l[c, k] = a[c, k] - (P[k] + anchors[c, k])
        n = math.sqrt(l[c, 0] * l[c, 0] + l[c, 1] * l[c, 1] + l[c, 2] * l[c, 2])
        length[c] = n
        for k in range(3):
            u[c, k] = l[c, k] / n if n > 0.0 else 0.0


@_jit
def sym3_eigvals(a00, a11, a22, a01, a02, a12):
    """Eigenvalues ``(λ_min, λ_mid, λ_max)`` of a symmetric 3×3 matrix, Smith's closed form
    (:func:`mcdpr_gym.model.kinematics.sym3_eigvals`)."""
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
           + a02 * (a01 * a12 - b11 * a02))
    r = det / (2.0 * p**3) if p > 0.0 else 0.0
    phi = math.acos(min(max(r, -1.0), 1.0)) / 3.0
    e_max = q + 2.0 * p * math.cos(phi)
    e_min = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return e_min, 3.0 * q - e_max - e_min, e_max


@_jit
def gram_eigvals(u):
    """Eigenvalues ``(λ_min, λ_mid, λ_max)`` of ``JᵀJ = Σ u_ij u_ijᵀ`` for ``u (8, 3)``."""
    g00 = g11 = g22 = g01 = g02 = g12 = 0.0
    for c in range(u.shape[0]):
        g00 += u[c, 0] * u[c, 0]
        g11 += u[c, 1] * u[c, 1]
        g22 += u[c, 2] * u[c, 2]
        g01 += u[c, 0] * u[c, 1]
        g02 += u[c, 0] * u[c, 2]
        g12 += u[c, 1] * u[c, 2]
    return sym3_eigvals(g00, g11, g22, g01, g02, g12)


@_jit
def gamma_k_eq10_11(u):
    """Eq. 8–11: ``γ_k = sqrt(λ_min / λ_max)`` of ``JᵀJ`` (``J`` rows ``u_ijᵀ``), in [0, 1]
    (:func:`mcdpr_gym.model.kinematics.gamma_k`)."""
    lam_min, _, lam_max = gram_eigvals(u)
    g = math.sqrt(max(lam_min, 0.0) / lam_max) if lam_max > 0.0 else 0.0
    return min(max(g, 0.0), 1.0)


# ---------------------------------------------------------------------------------------------
# Tipping (eq. 12–13) and the feasible tension polygons, γ_s (eq. 14)
# ---------------------------------------------------------------------------------------------


@_jit
def _world_contacts_eq12(bases, j, contacts, com, cw):
    """Base ``j``'s contact points in the world, written into ``cw (3, 2)`` [m], and its centre
    of mass ``(g_x, g_y)`` [m] (``contacts (3, 2)``, ``com (3,)`` in the base frame)."""
    cs, sn = math.cos(bases[j, 2]), math.sin(bases[j, 2])
    for n in range(3):
        cw[n, 0] = bases[j, 0] + (cs * contacts[n, 0] + -sn * contacts[n, 1])
        cw[n, 1] = bases[j, 1] + (sn * contacts[n, 0] + cs * contacts[n, 1])
    return bases[j, 0] + (cs * com[0] + -sn * com[1]), bases[j, 1] + (sn * com[0] + cs * com[1])


@_jit
def _support_edge_eq12(cw, n, gx, gy, base_weight):
    """Support edge ``n`` (contact ``n`` → ``n + 1``): its unit direction ``(u_x, u_y)`` and the
    base's gravity moment about it [N·m] (eq. 12)."""
    m = (n + 1) % 3
    ex, ey = cw[m, 0] - cw[n, 0], cw[m, 1] - cw[n, 1]
    norm = math.sqrt(ex * ex + ey * ey)
    ux, uy = ex / norm, ey / norm
    return ux, uy, -base_weight * (ux * (gy - cw[n, 1]) - uy * (gx - cw[n, 0]))


@_jit
def _lever_eq13(cw, n, a, c, ux, uy):
    """``u_edge × (contact_n − a_c)`` [m] (``u_edge,z = 0``): cable ``c``'s tension along its
    direction ``u_c`` gives the moment ``lever · u_c`` per newton about edge ``n`` (eq. 13)."""
    dx, dy, dz = cw[n, 0] - a[c, 0], cw[n, 1] - a[c, 1], 0.0 - a[c, 2]
    return uy * dz, -(ux * dz), ux * dy - uy * dx


@_jit
def tipping_levers_eq12_13(bases, a, contacts, com, base_weight, c0, K):
    """The part of eq. 12–13 that depends on the base poses only: the gravity moments ``c0 (4,
    3)`` [N·m] about the support edges and the levers ``K (4, 3, 2, 3)`` [m] with
    ``C[j, n, i] = K[j, n, i]·u_c`` (``c = 2j + i``; :func:`tipping_coefficients_eq12_13`; the
    reference's ``K`` in :func:`mcdpr_gym.model.tipping.tipping_coefficients`).
    ``bases (4, 3)`` [m, rad], exit points ``a (8, 3)`` [m]."""
    cw = np.empty((3, 2))
    for j in range(4):
        gx, gy = _world_contacts_eq12(bases, j, contacts, com, cw)
        for n in range(3):
            ux, uy, moment = _support_edge_eq12(cw, n, gx, gy, base_weight)
            c0[j, n] = moment
            for i in range(2):
                K[j, n, i, 0], K[j, n, i, 1], K[j, n, i, 2] = _lever_eq13(cw, n, a, 2 * j + i,
                                                                          ux, uy)


@_jit
def tipping_contract_eq12_13(K, u, C):
    """Eq. 12–13's cable terms: ``C[j, n, i] = K[j, n, i]·u_c`` (``c = 2j + i``) for the levers
    ``K (4, 3, 2, 3)`` of :func:`tipping_levers_eq12_13` and the cable directions ``u (8, 3)``;
    writes ``C (4, 3, 2)`` (:func:`mcdpr_gym.model.tipping._contract`)."""
    for j in range(4):
        for n in range(3):
            for i in range(2):
                c = 2 * j + i
                C[j, n, i] = (K[j, n, i, 0] * u[c, 0] + K[j, n, i, 1] * u[c, 1]
                              + K[j, n, i, 2] * u[c, 2])


@_jit
def tipping_coefficients_eq12_13(bases, a, u, contacts, com, base_weight, c0, C):
    """Eq. 12–13: moments ``m_Cn = c0[j, n] + C[j, n, 0] t_0j + C[j, n, 1] t_1j`` [N·m].

    ``bases (4, 3)`` [m, rad], ``a, u (8, 3)``, ``contacts (3, 2)`` and ``com (3,)`` [m] in the
    base frame, ``base_weight`` [N]; writes ``c0 (4, 3)`` and ``C (4, 3, 2)``
    (:func:`mcdpr_gym.model.tipping.tipping_coefficients`): the levers of
    :func:`tipping_levers_eq12_13` contracted on the fly, without storing them (the env's step
    calls this once per env).
    """
    cw = np.empty((3, 2))
    for j in range(4):
        gx, gy = _world_contacts_eq12(bases, j, contacts, com, cw)
        for n in range(3):
            ux, uy, moment = _support_edge_eq12(cw, n, gx, gy, base_weight)
            c0[j, n] = moment
            for i in range(2):
                c = 2 * j + i
                kx, ky, kz = _lever_eq13(cw, n, a, c, ux, uy)
                C[j, n, i] = kx * u[c, 0] + ky * u[c, 1] + kz * u[c, 2]


@_jit
def ftp_polygon_eq14(c0j, Cj, t_min, t_max, V):
    """Feasible tension polygon ``F_j``: the square ``[t_min, t_max]²`` [N] clipped by
    ``C[n]·t + c0[n] ≤ 0`` for n = 0, 1, 2 (Sutherland–Hodgman, as
    :func:`mcdpr_gym.model.tipping.ftp_polygon`). Writes the vertices, counter-clockwise, into
    ``V (MAX_VERTS, 2)`` and returns their count."""
    return ftp_polygon_into_eq14(c0j, Cj, t_min, t_max, V, np.empty_like(V))


@_jit
def ftp_polygon_into_eq14(c0j, Cj, t_min, t_max, V, W):
    """:func:`ftp_polygon_eq14` with the scratch ``W`` (the shape of ``V``) given."""
    V[0, 0], V[0, 1], V[1, 0], V[1, 1] = t_min, t_min, t_max, t_min
    V[2, 0], V[2, 1], V[3, 0], V[3, 1] = t_max, t_max, t_min, t_max
    k = 4
    for n in range(c0j.shape[0]):
        nx, ny, d = Cj[n, 0], Cj[n, 1], c0j[n]
        kn = 0
        for i in range(k):
            nxt = i + 1 if i + 1 < k else 0
            s = V[i, 0] * nx + V[i, 1] * ny + d
            sn = V[nxt, 0] * nx + V[nxt, 1] * ny + d
            if s <= 0.0 and kn < V.shape[0]:
                W[kn, 0], W[kn, 1] = V[i, 0], V[i, 1]
                kn += 1
            if (s <= 0.0) != (sn <= 0.0) and kn < V.shape[0]:
                frac = s / (s - sn)
                W[kn, 0] = V[i, 0] + frac * (V[nxt, 0] - V[i, 0])
                W[kn, 1] = V[i, 1] + frac * (V[nxt, 1] - V[i, 1])
                kn += 1
        V[:kn] = W[:kn]
        k = kn
    return k


@_jit
def polygon_area(V, k):
    """Area of the polygon ``V[:k]`` (shoelace formula), in the square of ``V``'s unit."""
    s = 0.0
    for i in range(k):
        nxt = i + 1 if i + 1 < k else 0
        s += V[i, 0] * V[nxt, 1] - V[i, 1] * V[nxt, 0]
    return 0.5 * abs(s)


@_jit
def gamma_s_eq14(c0, C, t_min, t_max):
    """Eq. 14: ``γ_s = min_j area(F_j) / Δt²`` in [0, 1] for ``c0 (4, 3)``, ``C (4, 3, 2)``
    (:func:`mcdpr_gym.model.tipping.gamma_s`)."""
    V = np.empty((MAX_VERTS, 2))
    return gamma_s_into_eq14(c0, C, t_min, t_max, V, np.empty_like(V))


@_jit
def gamma_s_into_eq14(c0, C, t_min, t_max, V, W):
    """:func:`gamma_s_eq14` with the scratch polygons ``V, W (MAX_VERTS, 2)`` given."""
    best = np.inf
    for j in range(c0.shape[0]):
        k = ftp_polygon_into_eq14(c0[j], C[j], t_min, t_max, V, W)
        best = min(best, polygon_area(V, k))
    return best / (t_max - t_min) ** 2


# ---------------------------------------------------------------------------------------------
# Exact distances to the cylindrical obstacles (eq. 5) and the cable lengths (eq. 6)
# ---------------------------------------------------------------------------------------------


@_jit
def _gap(lo, hi, h):
    return max(max(lo - h, -hi), 0.0)


@_jit
def _clip01(x):
    return min(max(x, 0.0), 1.0)


@_jit
def box_cylinder_distance_eq5(P, half, cyl):
    """Eq. 5 for the cube: distance [m] from the box ``P ± half`` to the cylinder
    ``cyl = [x, y, r, h]`` (:func:`mcdpr_gym.model.collision.box_cylinder_distance`)."""
    return box_cylinder_distance_xyz_eq5(P[0], P[1], P[2], half[0], half[1], half[2], cyl[0],
                                         cyl[1], cyl[2], cyl[3])


@_jit
def box_cylinder_distance_xyz_eq5(px, py, pz, hx, hy, hz, cx, cy, r, h):
    """:func:`box_cylinder_distance_eq5` on scalars [m] (no arrays passed, so no reference
    counts: the form the env's fused step calls)."""
    ex = max(abs(px - cx) - hx, 0.0)
    ey = max(abs(py - cy) - hy, 0.0)
    d_h = max(math.sqrt(ex * ex + ey * ey) - r, 0.0)
    d_z = _gap(pz - hz, pz + hz, h)
    return math.sqrt(d_h * d_h + d_z * d_z)


@_jit
def _segment_objective(qx, qy, vx, vy, z0, vz, r, h, s):
    """``F(s) = d(s)²`` along the segment with ``F'`` and ``F''``
    (:func:`mcdpr_gym.model.collision._objective`)."""
    px, py = qx + s * vx, qy + s * vy
    rho = math.sqrt(px * px + py * py)
    e_h = max(rho - r, 0.0)
    z = z0 + s * vz
    e_z = z - min(max(z, 0.0), h)
    qv = px * vx + py * vy
    vv = vx * vx + vy * vy
    inv_rho = 1.0 / rho if e_h > 0.0 else 0.0
    drho = qv * inv_rho
    f = e_h * e_h + e_z * e_z
    df = 2.0 * (e_h * drho + e_z * vz)
    d2f = 2.0 * ((drho * drho * r + vv * e_h) * inv_rho + (1.0 if e_z != 0.0 else 0.0) * (vz * vz))
    return f, df, d2f


@_jit
def _segment_minimise(qx, qy, vx, vy, z0, vz, r, h, lo, hi, tol):
    """Certified safeguarded Newton search of ``min d(s)`` on ``[lo, hi]``
    (:func:`mcdpr_gym.model.collision._minimise_in_brackets`, one pair)."""
    f_lo, df_lo, _ = _segment_objective(qx, qy, vx, vy, z0, vz, r, h, lo)
    f_hi, df_hi, _ = _segment_objective(qx, qy, vx, vy, z0, vz, r, h, hi)
    if df_hi <= 0.0:
        return math.sqrt(f_hi)
    if df_lo >= 0.0:
        return math.sqrt(f_lo)
    spread = math.sqrt(vx * vx + vy * vy + vz * vz) * (hi - lo)
    n_bisect = math.ceil(math.log2(spread / tol)) + 1 if spread > tol else 1
    max_iter = NEWTON_ITERS + n_bisect
    s = lo + (hi - lo) * (df_lo / (df_lo - df_hi))
    d = 0.0
    for it in range(max_iter):
        f, df, d2f = _segment_objective(qx, qy, vx, vy, z0, vz, r, h, s)
        if not df >= 0.0:
            lo = s
        if not df <= 0.0:
            hi = s
        if df == 0.0:
            lo, hi = s, s
        d = math.sqrt(f)
        err = (abs(df) / (2.0 * d) if d > 0.0 else 0.0) * (hi - lo)
        if err <= tol:
            return d
        newton = s - df / d2f
        use = it < NEWTON_ITERS - 1 and newton > lo and newton < hi
        s = newton if use else 0.5 * (lo + hi)
    return d


@_jit
def segment_cylinder_distance_eq5(p0, p1, cyl, tol, cutoff):
    """Eq. 5 for a cable: distance [m] from the segment ``p0 → p1`` to the solid cylinder
    ``cyl = [x, y, r, h]``, exact to ``tol`` [m] when at most ``cutoff`` [m], else a certified
    lower bound above ``cutoff`` (:func:`mcdpr_gym.model.collision.segment_cylinder_distance`)."""
    return segment_cylinder_distance_xyz_eq5(p0[0], p0[1], p0[2], p1[0], p1[1], p1[2], cyl[0],
                                             cyl[1], cyl[2], cyl[3], tol, cutoff)


@_jit
def segment_cylinder_distance_xyz_eq5(x0, y0, z0, x1, y1, z1, cx, cy, r, h, tol, cutoff):
    """:func:`segment_cylinder_distance_eq5` on scalars [m] (no arrays passed, so no reference
    counts: the form the env's fused step calls)."""
    qx, qy = x0 - cx, y0 - cy
    vx, vy, vz = x1 - x0, y1 - y0, z1 - z0
    vv = vx * vx + vy * vy
    flat = not vv > TINY_SQUARED
    s_perp = 0.0 if flat else -(qx * vx + qy * vy) / vv
    s_c = _clip01(s_perp)
    ax, ay = qx + s_c * vx, qy + s_c * vy
    e_h = max(math.sqrt(ax * ax + ay * ay) - r, 0.0)
    z_end = z0 + vz
    d_z = _gap(min(z0, z_end), max(z0, z_end), h)
    lower = math.sqrt(e_h * e_h + d_z * d_z)
    if lower > cutoff:
        return lower
    bx, by = qx + s_perp * vx, qy + s_perp * vy
    rho_perp = math.sqrt(bx * bx + by * by)
    chord2 = max((r - rho_perp) * (r + rho_perp), 0.0)
    half = 0.0 if flat else math.sqrt(chord2 / vv)
    ha = 0.0 if flat else _clip01(s_perp - half)
    hb = 1.0 if flat else _clip01(s_perp + half)
    s_bottom = -z0 / vz if vz != 0.0 else 0.0
    s_top = (h - z0) / vz if vz != 0.0 else 1.0
    lo = min(hb, _clip01(max(s_bottom, s_top)))
    hi = max(ha, _clip01(min(s_bottom, s_top)))
    if not hi > lo:
        return lower
    return _segment_minimise(qx, qy, vx, vy, z0, vz, r, h, lo, hi, tol)


@_jit
def cable_length_margin_eq6(length, l_min, l_max):
    """Eq. 6: ``min_ij min(‖l_ij‖ − l_min, l_max − ‖l_ij‖)`` [m] over the cables ``length (8,)``."""
    m = np.inf
    for c in range(length.shape[0]):
        m = min(m, min(length[c] - l_min, l_max - length[c]))
    return m


# ---------------------------------------------------------------------------------------------
# Wrench feasibility with tipping (eq. 7): the exact capacity margin
# ---------------------------------------------------------------------------------------------


@_jit
def _support_margin(cx, cy, cz, u, V, k, f):
    """``min(h_Z(c) − cᵀf, h_Z(−c) + cᵀf)`` for the unit normal ``c`` of the wrench zonotope."""
    h_plus, h_minus = 0.0, 0.0
    for j in range(4):
        p0 = u[2 * j, 0] * cx + u[2 * j, 1] * cy + u[2 * j, 2] * cz
        p1 = u[2 * j + 1, 0] * cx + u[2 * j + 1, 1] * cy + u[2 * j + 1, 2] * cz
        hi, lo = -np.inf, np.inf
        for v in range(k[j]):
            dot = V[j, v, 0] * p0 + V[j, v, 1] * p1
            hi, lo = max(hi, dot), min(lo, dot)
        h_plus += hi
        h_minus -= lo
    cf = cx * f[0] + cy * f[1] + cz * f[2]
    return min(h_plus - cf, h_minus + cf)


@_jit
def _normal_margin(nx, ny, nz, u, V, k, f, best):
    """Fold one candidate facet normal into the running margin ``best`` (skipped when
    degenerate); returns ``(best, whether it counted)``."""
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if not norm > 1e-12:
        return best, False
    return min(best, _support_margin(nx / norm, ny / norm, nz / norm, u, V, k, f)), True


@_jit
def capacity_margin_eq7(u, c0, C, t_min, t_max, f):
    """Eq. 7: signed distance [N] of the weight ``f = −m_e g`` to the available wrench set
    ``Z = Σ_j W_j F_j``; positive iff equilibrium tensions exist with no base tipping
    (:func:`mcdpr_gym.model.statics.wrench_capacity_margin`, one state; ``-inf`` when a polygon
    is empty or ``J`` is rank-deficient).

    The facet normals of ``Z`` are the summands' ``u_0j × u_1j`` and the cross products of edges
    ``W_j e × W_m e'`` of two different summands.
    """
    return capacity_margin_until_eq7(u, c0, C, t_min, t_max, f, -np.inf)


@_jit
def capacity_margin_until_eq7(u, c0, C, t_min, t_max, f, stop):
    """:func:`capacity_margin_eq7` that returns as soon as one facet normal puts the margin at or
    below ``stop`` [N] (then with a value ≤ ``stop``, not the margin): the exact margin whenever
    it is above ``stop``, so ``margin > stop`` is decided exactly. ``stop = -inf``: the margin."""
    V = np.empty((4, MAX_VERTS, 2))
    return capacity_margin_into_eq7(u, c0, C, t_min, t_max, f, stop, V, np.empty(4, np.int64),
                                    np.empty((4, MAX_VERTS, 3)), np.empty((MAX_VERTS, 2)))


@_jit
def capacity_margin_into_eq7(u, c0, C, t_min, t_max, f, stop, V, k, E, W):
    """:func:`capacity_margin_until_eq7` with its scratch given: the polygons ``V (4, MAX_VERTS,
    2)`` and their counts ``k (4,)``, their edges mapped to wrenches ``E (4, MAX_VERTS, 3)``
    (``W_j e``) and the clipping's ``W (MAX_VERTS, 2)``."""
    for j in range(4):
        k[j] = ftp_polygon_into_eq14(c0[j], C[j], t_min, t_max, V[j], W)
        if not polygon_area(V[j], k[j]) > 0.0:
            return -np.inf
    if not gram_eigvals(u)[0] > 1e-9:
        return -np.inf
    for j in range(4):
        for v in range(k[j]):
            nxt = v + 1 if v + 1 < k[j] else 0
            e0, e1 = V[j, nxt, 0] - V[j, v, 0], V[j, nxt, 1] - V[j, v, 1]
            for x in range(3):
                E[j, v, x] = e0 * u[2 * j, x] + e1 * u[2 * j + 1, x]
    best, any_good = np.inf, False
    for j in range(4):
        a, b = u[2 * j], u[2 * j + 1]
        best, good = _normal_margin(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                                    a[0] * b[1] - a[1] * b[0], u, V, k, f, best)
        any_good |= good
        if best <= stop:
            return best
    for p in range(PAIRS.shape[0]):
        j, m = PAIRS[p, 0], PAIRS[p, 1]
        for v in range(k[j]):
            a = E[j, v]
            for w in range(k[m]):
                b = E[m, w]
                best, good = _normal_margin(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                                            a[0] * b[1] - a[1] * b[0], u, V, k, f, best)
                any_good |= good
                if best <= stop:
                    return best
    return best if any_good else -np.inf


# ---------------------------------------------------------------------------------------------
# Batch drivers: what the checker and the end-effector search call
# ---------------------------------------------------------------------------------------------


@_jit
def performance_batch(bases, P, heights, anchors, contacts, com, base_weight, t_min, t_max):
    """``(γ_k, γ_s)`` per end-effector position ``P (N, 3)`` for base poses ``bases (B, 4, 3)``
    (B = 1 or N) (:func:`mcdpr_gym.model.indices.performance`)."""
    n = P.shape[0]
    gk, gs = np.empty(n), np.empty(n)
    a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
    length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
    for r in range(n):
        b = bases[0] if bases.shape[0] == 1 else bases[r]
        cable_state_eq1(b, P[r], heights, anchors, a, l, length, u)
        tipping_coefficients_eq12_13(b, a, u, contacts, com, base_weight, c0, C)
        gk[r] = gamma_k_eq10_11(u)
        gs[r] = gamma_s_eq14(c0, C, t_min, t_max)
    return gk, gs


@_jit
def cable_obstacle_margin_eq5(P, a, anchors, half, obstacles, L_c, cutoff):
    """Eq. 5: least clearance − ``L_c`` [m] of the 8 cables and the cube over all obstacles
    (``inf`` without obstacles), exact where below ``cutoff`` [m]
    (:func:`mcdpr_gym.model.constraints.cable_obstacle_margin`, reduced by ``min``)."""
    return cable_obstacle_margin_until_eq5(P, a, anchors, half, obstacles, L_c, cutoff, -np.inf)


@_jit
def cable_obstacle_margin_until_eq5(P, a, anchors, half, obstacles, L_c, cutoff, stop):
    """:func:`cable_obstacle_margin_eq5` that returns as soon as the margin is at or below
    ``stop`` [m] (then with a value ≤ ``stop``); ``stop = -inf``: the margin. The cube first: it
    is one cheap distance per obstacle."""
    m5 = np.inf
    for q in range(obstacles.shape[0]):
        m5 = min(m5, box_cylinder_distance_eq5(P, half, obstacles[q]) - L_c)
        if m5 <= stop:
            return m5
    B = np.empty(3)
    for c in range(8):
        for x in range(3):
            B[x] = P[x] + anchors[c, x]
        for q in range(obstacles.shape[0]):
            d = segment_cylinder_distance_eq5(B, a[c], obstacles[q], 1e-10, cutoff)
            m5 = min(m5, d - L_c)
            if m5 <= stop:
                return m5
    return m5


@_jit
def cable_obstacle_holds_eq5(P, a, anchors, half, obstacles, L_c, slack):
    """Whether eq. 5 holds with ``slack`` [m] for the cube at ``P`` and its 8 cables to the exit
    points ``a (8, 3)``: :func:`cable_obstacle_margin_until_eq5` ``> slack``, decided without
    the obstacles whose axis lies more than ``r + L_c + slack`` (and 1e-9 m) from the box
    round the cube, the cables' ends and so the cables: no point of them comes that close."""
    lo_x, hi_x = P[0] - half[0], P[0] + half[0]
    lo_y, hi_y = P[1] - half[1], P[1] + half[1]
    for c in range(8):
        lo_x, hi_x = min(lo_x, a[c, 0], P[0] + anchors[c, 0]), max(hi_x, a[c, 0],
                                                                  P[0] + anchors[c, 0])
        lo_y, hi_y = min(lo_y, a[c, 1], P[1] + anchors[c, 1]), max(hi_y, a[c, 1],
                                                                  P[1] + anchors[c, 1])
    reach = L_c + slack + 1e-9
    for q in range(obstacles.shape[0]):
        cx, cy, r, h = obstacles[q, 0], obstacles[q, 1], obstacles[q, 2], obstacles[q, 3]
        dx, dy = max(lo_x - cx, cx - hi_x, 0.0), max(lo_y - cy, cy - hi_y, 0.0)
        if math.sqrt(dx * dx + dy * dy) - r > reach:
            continue
        if not box_cylinder_distance_eq5(P, half, obstacles[q]) - L_c > slack:
            return False
        for c in range(8):
            d = segment_cylinder_distance_xyz_eq5(
                P[0] + anchors[c, 0], P[1] + anchors[c, 1], P[2] + anchors[c, 2], a[c, 0],
                a[c, 1], a[c, 2], cx, cy, r, h, 1e-10, L_c + slack)
            if not d - L_c > slack:
                return False
    return True


@_jit
def ee_margins_batch(bases, P, heights, anchors, contacts, com, base_weight, f, t_min, t_max,
                     half, obstacles, L_c, l_min, l_max, slack, tip_margin, tip_load, wrench):
    """Smallest eq. 5–6 margin [m] (and eq. 7 [N] when ``wrench``) less ``slack`` per position
    ``P (N, 3)`` for base poses ``bases (B, 4, 3)`` (B = 1 or N); ``-inf`` for eq. 7 where eq.
    5–6 fail. ``tip_load (N, 4, 3)`` [N·m] (or ``(0, 4, 3)``: none) is added to the gravity
    moments, as is ``tip_margin`` [N·m]. Mirrors :meth:`planners.validity.Checker.ee_margins`."""
    n = P.shape[0]
    out = np.empty(n)
    a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
    length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
    for r in range(n):
        b = bases[0] if bases.shape[0] == 1 else bases[r]
        cable_state_eq1(b, P[r], heights, anchors, a, l, length, u)
        m5 = cable_obstacle_margin_eq5(P[r], a, anchors, half, obstacles, L_c, L_c + slack[0])
        m6 = cable_length_margin_eq6(length, l_min, l_max)
        geo = min(m5 - slack[0], m6 - slack[1] + 1e-12)
        if not wrench:
            out[r] = geo
            continue
        if not geo > 0.0:
            out[r] = -np.inf
            continue
        tipping_coefficients_eq12_13(b, a, u, contacts, com, base_weight, c0, C)
        c0 += tip_margin
        if tip_load.shape[0] > 0:
            c0 += tip_load[r]
        cap = capacity_margin_eq7(u, c0, C, t_min, t_max, f)
        out[r] = min(geo, cap - slack[2])
    return out


@_jit
def column_clearance_eq5(b, P, half, column_radius, column_height, L_c):
    """Eq. 5 for the robot's own columns: least distance [m] from the cube at ``P`` to the four
    lifting columns of the bases ``b (4, 3)``, less ``L_c``
    (:func:`mcdpr_gym.model.constraints.column_clearance_margin`, reduced by ``min``)."""
    m = np.inf
    for j in range(4):
        m = min(m, box_cylinder_distance_xyz_eq5(P[0], P[1], P[2], half[0], half[1], half[2],
                                                 b[j, 0], b[j, 1], column_radius,
                                                 column_height) - L_c)
    return m


@_jit
def columns_and_eq6_hold(b, P, heights, anchors, half, column_radius, column_height, L_c,
                         l_min, l_max, slack, a, l, length, u):
    """The cheap first tests of an end-effector cell ``P`` [m] at base poses ``b (4, 3)``: the
    columns keep ``L_c + slack[0]`` (:func:`column_clearance_eq5`) and every cable length keeps
    ``slack[1]`` inside eq. 6. Fills the cable state ``a, l, length, u`` (eq. 1) when the columns
    pass."""
    if not column_clearance_eq5(b, P, half, column_radius, column_height, L_c) - slack[0] > 0.0:
        return False
    cable_state_eq1(b, P, heights, anchors, a, l, length, u)
    return cable_length_margin_eq6(length, l_min, l_max) - slack[1] + 1e-12 > 0.0


@_jit
def candidate_gamma_batch(bases, P, heights, anchors, contacts, com, base_weight, t_min, t_max,
                          half, L_c, l_min, l_max, slack, column_radius, column_height):
    """γ = γ_k + γ_s per candidate cell ``P (N, 3)`` [m] for base poses ``bases (B, 4, 3)`` (B = 1
    or N), as :func:`performance_batch`, but ``-inf`` where the cell fails the two cheap tests
    that :func:`ee_feasible_batch` makes first at the same pose and ``slack``: the columns'
    clearance (eq. 5) and eq. 6. Those cells are never feasible, so Algorithm 4, which orders
    the cells by γ and keeps the first feasible, needs no γ for them."""
    n = P.shape[0]
    g = np.full(n, -np.inf)
    a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
    length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
    K, V, W = np.empty((4, 3, 2, 3)), np.empty((MAX_VERTS, 2)), np.empty((MAX_VERTS, 2))
    levers_of_bases0 = False  # c0 and K depend on the pose alone (a: the exit points)
    for r in range(n):
        b = bases[0] if bases.shape[0] == 1 else bases[r]
        if not columns_and_eq6_hold(b, P[r], heights, anchors, half, column_radius,
                                    column_height, L_c, l_min, l_max, slack, a, l, length, u):
            continue
        if bases.shape[0] > 1 or not levers_of_bases0:
            tipping_levers_eq12_13(b, a, contacts, com, base_weight, c0, K)
            levers_of_bases0 = bases.shape[0] == 1
        tipping_contract_eq12_13(K, u, C)
        g[r] = gamma_k_eq10_11(u) + gamma_s_into_eq14(c0, C, t_min, t_max, V, W)
    return g


@_jit
def ee_scratch():
    """The scratch arrays of :func:`ee_feasible_eq5_7`: ``a, l, u (8, 3)``, ``length (8,)``,
    ``C (4, 3, 2)``, ``c0 (4, 3)``, the polygons ``V (4, MAX_VERTS, 2)`` and counts ``k (4,)``,
    ``E (4, MAX_VERTS, 3)`` and ``W (MAX_VERTS, 2)``."""
    return (np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty(8),
            np.empty((4, 3, 2)), np.empty((4, 3)), np.empty((4, MAX_VERTS, 2)),
            np.empty(4, np.int64), np.empty((4, MAX_VERTS, 3)), np.empty((MAX_VERTS, 2)))


@_jit
def pose_levers_eq12_13(b, heights, contacts, com, base_weight, a, c0, K):
    """:func:`tipping_levers_eq12_13` of the base poses ``b (4, 3)`` alone: the exit points
    ``a (8, 3)`` (eq. 1, written) do not depend on the end-effector."""
    for c in range(8):
        a[c, 0], a[c, 1], a[c, 2] = b[c // 2, 0], b[c // 2, 1], heights[c]
    tipping_levers_eq12_13(b, a, contacts, com, base_weight, c0, K)


@_jit
def ee_feasible_eq5_7(b, P, c0b, K, heights, anchors, f, t_min, t_max, half, obstacles, L_c,
                      l_min, l_max, slack, tip_margin, tip_load, r, column_radius,
                      column_height, scratch):
    """Whether the cell ``P`` [m] at base poses ``b (4, 3)`` keeps the margins ``slack`` of eq.
    5–7: the columns, eq. 6, then eq. 5 (the cube and the cables, obstacle by obstacle, the far
    ones skipped) and eq. 7, each stopping at the first term that settles the answer
    (:func:`cable_obstacle_holds_eq5`, :func:`capacity_margin_until_eq7`). ``c0b, K``: the
    pose's gravity moments and levers (:func:`pose_levers_eq12_13`); ``tip_margin`` [N·m] and
    ``tip_load[r] (4, 3)`` [N·m] are added to the gravity moments (no load when ``tip_load``
    has no rows). ``scratch``: :func:`ee_scratch`."""
    a, l, u, length, C, c0, V, k, E, W = scratch
    if not columns_and_eq6_hold(b, P, heights, anchors, half, column_radius, column_height,
                                L_c, l_min, l_max, slack, a, l, length, u):
        return False
    if not cable_obstacle_holds_eq5(P, a, anchors, half, obstacles, L_c, slack[0]):
        return False
    tipping_contract_eq12_13(K, u, C)
    for j in range(4):
        for n in range(3):
            c0[j, n] = c0b[j, n] + tip_margin
            if tip_load.shape[0] > 0:
                c0[j, n] += tip_load[r, j, n]
    return capacity_margin_into_eq7(u, c0, C, t_min, t_max, f, slack[2], V, k, E,
                                    W) - slack[2] > 0.0


@_jit
def ee_feasible_batch(bases, P, heights, anchors, contacts, com, base_weight, f, t_min, t_max,
                      half, obstacles, L_c, l_min, l_max, slack, tip_margin, tip_load,
                      column_radius, column_height):
    """Flags ``(N,)``: the robot's columns keep ``L_c + slack[0]`` and ``ee_margins_batch(...,
    wrench=True) > 0`` for the same arguments (what :meth:`planners.validity.Checker.ee_margins`
    returns, > 0), decided with the early exits of :func:`ee_feasible_eq5_7`. What the
    end-effector search and the dense re-check need, where most candidates fail."""
    n = P.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    scratch = ee_scratch()
    a, c0b, K = np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3))
    for r in range(n):
        b = bases[0] if bases.shape[0] == 1 else bases[r]
        if r == 0 or bases.shape[0] > 1:
            pose_levers_eq12_13(b, heights, contacts, com, base_weight, a, c0b, K)
        out[r] = ee_feasible_eq5_7(b, P[r], c0b, K, heights, anchors, f, t_min, t_max, half,
                                   obstacles, L_c, l_min, l_max, slack, tip_margin, tip_load, r,
                                   column_radius, column_height, scratch)
    return out


@_jit
def ee_geometry_batch(bases, P, heights, anchors, half, obstacles, L_c, l_min, l_max, slack,
                      column_radius, column_height):
    """Flags ``(N,)``: the cell ``P[r]`` [m] at base poses ``bases (B, 4, 3)`` (B = 1 or N) keeps
    ``slack[0]`` of eq. 5 (the columns, the cube and the cables) and ``slack[1]`` of eq. 6, the
    constraints that depend on the geometry alone: ``ee_margins_batch(..., wrench=False) > 0``
    with the columns (:meth:`planners.validity.Checker.ee_margins`), decided with the early
    exits of :func:`ee_feasible_eq5_7`."""
    n = P.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    a, l, u, length = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty(8)
    for r in range(n):
        b = bases[0] if bases.shape[0] == 1 else bases[r]
        out[r] = (columns_and_eq6_hold(b, P[r], heights, anchors, half, column_radius,
                                       column_height, L_c, l_min, l_max, slack, a, l, length, u)
                  and cable_obstacle_holds_eq5(P[r], a, anchors, half, obstacles, L_c,
                                               slack[0]))
    return out


@_jit
def best_feasible_alg4(bases, around, P, start, k, heights, anchors, contacts, com, base_weight,
                       f, t_min, t_max, half, obstacles, L_c, l_min, l_max, slack, tip_margin,
                       column_radius, column_height):
    """Algorithm 4's lazy search for many waypoints: for waypoint ``q`` (poses ``bases[q] (4,
    3)``), its candidates ``P[start[q]:start[q + 1]]`` [m], already in decreasing γ, are checked
    one by one (:func:`ee_feasible_eq5_7` with ``slack``) until ``k`` are feasible at
    ``bases[q]`` and at every pose ``around[q] (S, 4, 3)`` (``S = 0``: none). Returns their
    offsets from ``start[q]`` ``(Q, k)`` (−1 past the last found) and the number of
    (cell, pose) checks made."""
    Q, S = bases.shape[0], around.shape[1]
    found = np.full((Q, k), -1, dtype=np.int64)
    checks = 0
    scratch = ee_scratch()
    a, c0b, K = np.empty((8, 3)), np.empty((S + 1, 4, 3)), np.empty((S + 1, 4, 3, 2, 3))
    no_load = np.zeros((0, 4, 3))
    for q in range(Q):
        for s in range(S + 1):  # the levers of the waypoint's pose (s = 0) and those around
            pose_levers_eq12_13(bases[q] if s == 0 else around[q, s - 1], heights, contacts,
                                com, base_weight, a, c0b[s], K[s])
        n = 0
        for i in range(start[q], start[q + 1]):
            ok = True
            for s in range(S + 1):
                b = bases[q] if s == 0 else around[q, s - 1]
                checks += 1
                if not ee_feasible_eq5_7(b, P[i], c0b[s], K[s], heights, anchors, f, t_min,
                                         t_max, half, obstacles, L_c, l_min, l_max, slack,
                                         tip_margin, no_load, 0, column_radius, column_height,
                                         scratch):
                    ok = False
                    break
            if ok:
                found[q, n] = i - start[q]
                n += 1
                if n == k:
                    break
    return found, checks


@_jit
def point_segment_distance_2d(px, py, ax, ay, bx, by):
    """Distance [m] from the point ``p`` to the segment ``a → b`` in the plane
    (:func:`planners.validity.point_segment_distance`)."""
    abx, aby = bx - ax, by - ay
    apx, apy = px - ax, py - ay
    denom = abx**2 + aby**2
    s = (apx * abx + apy * aby) / denom if denom > 0.0 else 0.0
    s = _clip01(s)
    return math.hypot(apx - s * abx, apy - s * aby)


@_jit
def move_violations_eq2_3(M0, M1, lower, upper, obs_xy, clear, L_m):
    """Eq. 2, eq. 3 and the arena for straight simultaneous moves ``M0 (4, 2) → M1 (N, 4, 2)``:
    per-base flags ``(N, 4)`` (:meth:`planners.validity.Checker.move_violations`)."""
    n = M1.shape[0]
    bad = np.zeros((n, 4), dtype=np.bool_)
    for r in range(n):
        for j in range(4):
            x, y = M1[r, j, 0], M1[r, j, 1]
            bad[r, j] = x < lower[0] or x > upper[0] or y < lower[1] or y > upper[1]
            for q in range(obs_xy.shape[0]):
                if point_segment_distance_2d(obs_xy[q, 0], obs_xy[q, 1], M0[j, 0], M0[j, 1],
                                             x, y) <= clear[q]:
                    bad[r, j] = True
        for p in range(PAIRS.shape[0]):
            i, j = PAIRS[p, 0], PAIRS[p, 1]
            d = point_segment_distance_2d(0.0, 0.0, M0[i, 0] - M0[j, 0], M0[i, 1] - M0[j, 1],
                                          M1[r, i, 0] - M1[r, j, 0], M1[r, i, 1] - M1[r, j, 1])
            if d <= L_m:
                bad[r, i] = True
                bad[r, j] = True
    return bad


@_jit
def turn_violations_eq4(d_prev, M0, M1, cos_beta):
    """Eq. 4: flags ``(N, 4)``, the turn from the last unit direction ``d_prev (4, 2)`` to the
    move ``M0 (4, 2) → M1 (N, 4, 2)`` is at least ``β_max`` (``cos_beta = cos β_max``)
    (:meth:`planners.validity.Checker.turn_violations`)."""
    n = M1.shape[0]
    bad = np.zeros((n, 4), dtype=np.bool_)
    for r in range(n):
        for j in range(4):
            dx, dy = M1[r, j, 0] - M0[j, 0], M1[r, j, 1] - M0[j, 1]
            nn = math.sqrt(dx * dx + dy * dy)
            started = math.sqrt(d_prev[j, 0] ** 2 + d_prev[j, 1] ** 2) > 0.0
            if nn > 1e-12 and started:
                bad[r, j] = (dx * d_prev[j, 0] + dy * d_prev[j, 1]) / nn <= cos_beta
    return bad


@_jit
def _trailer_rate(th, dpx, dpy, d):
    """``dθ/du = (−sin θ · p'_x + cos θ · p'_y) / d`` [rad per path unit]."""
    return (-math.sin(th) * dpx + math.cos(th) * dpy) / d


@_jit
def trailer_headings_rk4(dp, theta0, h, d, th):
    """Headings ``th (n + 1, B)`` [rad] of differential-drive bases whose columns, ``d`` [m]
    ahead of the axle, follow paths with derivatives ``dp (2n + 1, B, 2)`` at the nodes and
    midpoints of ``n`` RK4 steps of ``h`` path units, from ``theta0 (B,)``
    (:class:`planners.timing.TrailerHeadings`, the same operations in the same order)."""
    th[0, :] = theta0
    for k in range(th.shape[0] - 1):
        a, m, b = 2 * k, 2 * k + 1, 2 * k + 2
        for j in range(th.shape[1]):
            t = th[k, j]
            k1 = _trailer_rate(t, dp[a, j, 0], dp[a, j, 1], d)
            k2 = _trailer_rate(t + 0.5 * h * k1, dp[m, j, 0], dp[m, j, 1], d)
            k3 = _trailer_rate(t + 0.5 * h * k2, dp[m, j, 0], dp[m, j, 1], d)
            k4 = _trailer_rate(t + h * k3, dp[b, j, 0], dp[b, j, 1], d)
            th[k + 1, j] = t + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


_warm: set[str] = set()  # the parts of warm_up() done in this process


def warm_up(margins: bool = False) -> float:
    """Load the drivers that the collaborative planner calls from the on-disk cache (compiling
    them on a cold cache) with tiny inputs of the types the checker passes; returns the seconds
    it took. With ``margins``, also :func:`ee_margins_batch`
    (:meth:`planners.validity.Checker.ee_margins`), the dearest driver to compile, which only
    the iterative baseline calls while planning: left out by default, so that a first ``mcdpr
    plan`` does not compile it (results/compiled-core/cold-compile-2026-12-25.txt).
    :mod:`planners.validity` calls this once at import, and
    :func:`planners.registry.prepare_planner` with ``margins`` for the iterative baseline, so
    that no plan's time limit pays for them. A driver not loaded here compiles or loads at its
    first call."""
    import time

    t0 = time.perf_counter()
    f3, f2 = np.zeros((1, 4, 3)), np.zeros((1, 4, 2))
    robot = (np.zeros(8), np.zeros((8, 3)), np.ones((3, 2)), np.zeros(3), 1.0)
    if "planner" not in _warm:
        candidate_gamma_batch(f3, np.zeros((1, 3)), *robot, 0.0, 1.0, np.zeros(3), 0.0, 0.0,
                              1.0, np.zeros(3), 0.1, 1.0)
        ee_feasible_batch(f3, np.zeros((1, 3)), *robot, np.zeros(3), 0.0, 1.0, np.zeros(3),
                          np.zeros((0, 4)), 0.0, 0.0, 1.0, np.zeros(3), 0.0, np.zeros((0, 4, 3)),
                          0.1, 1.0)
        best_feasible_alg4(f3, np.zeros((1, 0, 4, 3)), np.zeros((1, 3)), np.array([0, 1]), 1,
                           *robot, np.zeros(3), 0.0, 1.0, np.zeros(3), np.zeros((0, 4)), 0.0,
                           0.0, 1.0, np.zeros(3), 0.0, 0.1, 1.0)
        move_violations_eq2_3(np.zeros((4, 2)), f2, np.zeros(2), np.ones(2), np.zeros((0, 2)),
                              np.zeros(0), 0.0)
        turn_violations_eq4(np.zeros((4, 2)), np.zeros((4, 2)), f2, 0.0)
        trailer_headings_rk4(np.zeros((3, 4, 2)), np.zeros(4), 0.1, 1.0, np.zeros((2, 4)))
        ee_geometry_batch(f3, np.zeros((1, 3)), np.zeros(8), np.zeros((8, 3)), np.zeros(3),
                          np.zeros((0, 4)), 0.0, 0.0, 1.0, np.zeros(3), 0.1, 1.0)
        _warm.add("planner")
    if margins and "margins" not in _warm:
        ee_margins_batch(f3, np.zeros((1, 3)), *robot, np.zeros(3), 0.0, 1.0, np.zeros(3),
                         np.zeros((0, 4)), 0.0, 0.0, 1.0, np.zeros(3), 0.0, np.zeros((0, 4, 3)),
                         True)
        _warm.add("margins")
    return time.perf_counter() - t0
